//! Reading the file, applying the environment and the command line, and naming what is wrong.
//!
//! The file is deserialized strictly with the `toml` crate first, so a bad value gets its line
//! number. The `IMCD_*` variables are collected by the `config` crate's `Environment` source
//! (prefix, `__` nesting, lower-casing), then each value is typed as a TOML literal and merged
//! into the file's table, which is deserialized again. We do not use the `config` crate's own
//! deserializer: it coerces freely (`lambda = true` becomes 1.0, `mlockall = "yes"` becomes
//! true), which would defeat the point of validating every value.

use super::control::ControlFile;
use super::error::one_line;
use super::{
    validate, ActuatorConfig, BusConfig, Config, ConfigError, ControlConfig, LoopConfig,
    TelemetryConfig,
};
use config::Source;
use serde::Deserialize;
use std::path::Path;

/// Where the daemon looks for its config when `--config` is not given.
pub const DEFAULT_PATH: &str = "/etc/imcd/imcd.toml";
/// The prefix of environment overrides (`IMCD_BUS__INTERFACE=vcan0`).
pub const ENV_PREFIX: &str = "IMCD";

/// Command-line overrides, applied last.
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    /// `--interface`: replaces `bus.interface`.
    pub interface: Option<String>,
    /// `--allow-unstable`: sets `control.allow_unstable`.
    pub allow_unstable: bool,
}

/// The file as written: like [`Config`], with `[control]` not yet resolved.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct ConfigFile {
    bus: BusConfig,
    #[serde(rename = "loop")]
    run_loop: LoopConfig,
    control: ControlFile,
    actuator: ActuatorConfig,
    safety: crate::safety::EnvelopeConfig,
    setpoint: crate::imc::setpoint::SetpointConfig,
    telemetry: TelemetryConfig,
}

/// Loads `path` with the process environment's `IMCD_*` overrides and the command line's.
pub fn load(path: &Path, overrides: &Overrides) -> Result<Config, ConfigError> {
    load_with_env(path, None, overrides)
}

/// Like [`load`], with the environment given as `(name, value)` pairs instead of the process's
/// (only the `IMCD_*` ones are looked at), so tests need not touch the process environment.
pub fn load_from<I>(path: &Path, env: I, overrides: &Overrides) -> Result<Config, ConfigError>
where
    I: IntoIterator<Item = (String, String)>,
{
    load_with_env(path, Some(env.into_iter().collect()), overrides)
}

/// Largest config file read, bytes (checked before reading).
pub const MAX_CONFIG_BYTES: u64 = crate::can::file::MAX_TOML_BYTES;

fn load_with_env(
    path: &Path,
    env: Option<config::Map<String, String>>,
    overrides: &Overrides,
) -> Result<Config, ConfigError> {
    let text =
        crate::can::file::read_capped_to_string(path, MAX_CONFIG_BYTES).map_err(|error| {
            ConfigError::Read {
                path: path.to_owned(),
                error,
            }
        })?;
    load_str(&text, path, env, overrides)
}

/// Like [`load_from`], with the file's text given (`path` only names it in errors): for the
/// fuzz target, which has no file.
#[doc(hidden)]
pub fn load_text<I>(
    text: &str,
    path: &Path,
    env: I,
    overrides: &Overrides,
) -> Result<Config, ConfigError>
where
    I: IntoIterator<Item = (String, String)>,
{
    load_str(text, path, Some(env.into_iter().collect()), overrides)
}

fn load_str(
    text: &str,
    path: &Path,
    env: Option<config::Map<String, String>>,
    overrides: &Overrides,
) -> Result<Config, ConfigError> {
    let file_error = |e: serde_path_to_error::Error<toml::de::Error>| {
        let key = dotted(e.path());
        let inner = e.into_inner();
        let line = inner
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
            .unwrap_or(1);
        ConfigError::File {
            path: path.to_owned(),
            line,
            key,
            message: one_line(inner.message()),
        }
    };
    let mut file: ConfigFile =
        serde_path_to_error::deserialize(toml::Deserializer::new(text)).map_err(file_error)?;

    let env_vars = env_overrides(env)?;
    if !env_vars.is_empty() {
        // The file parsed above, so it parses as a table too.
        let mut table: toml::Table =
            text.parse()
                .map_err(|e: toml::de::Error| ConfigError::File {
                    path: path.to_owned(),
                    line: 1,
                    key: None,
                    message: one_line(e.message()),
                })?;
        for (key, value) in &env_vars {
            insert(&mut table, key, value.clone())?;
        }
        file = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| env_error(&env_vars, e))?;
    }

    if let Some(interface) = &overrides.interface {
        file.bus.interface = interface.clone();
    }
    let origin = |e| attribute(e, path, &env_vars, overrides);
    let control = file
        .control
        .resolve(file.run_loop.rate_hz)
        .map_err(origin)?;
    let config = Config {
        bus: file.bus,
        run_loop: file.run_loop,
        control: ControlConfig {
            allow_unstable: control.allow_unstable || overrides.allow_unstable,
            ..control
        },
        actuator: file.actuator,
        safety: file.safety,
        setpoint: file.setpoint,
        telemetry: file.telemetry,
    };
    validate::validate(&config).map_err(origin)?;
    Ok(config)
}

/// Says where an out-of-bounds value came from: the command line, a variable or the file.
fn attribute(
    e: ConfigError,
    path: &Path,
    env_vars: &[(String, toml::Value)],
    overrides: &Overrides,
) -> ConfigError {
    let ConfigError::Invalid { key, message, .. } = e else {
        return e;
    };
    let origin = if key == "bus.interface" && overrides.interface.is_some() {
        "--interface: ".to_owned()
    } else if env_vars.iter().any(|(k, _)| *k == key) {
        format!("environment {}: ", var_name(&key))
    } else {
        format!("{}: ", path.display())
    };
    ConfigError::Invalid {
        origin,
        key,
        message,
    }
}

/// `IMCD_*` variables as (dotted key, typed value), sorted so errors are reproducible.
fn env_overrides(
    env: Option<config::Map<String, String>>,
) -> Result<Vec<(String, toml::Value)>, ConfigError> {
    let source = config::Environment::with_prefix(ENV_PREFIX)
        .prefix_separator("_")
        .separator("__")
        .source(env);
    let collected = source.collect().map_err(|e| ConfigError::Env {
        var: format!("{ENV_PREFIX}_*"),
        key: None,
        message: one_line(&e.to_string()),
    })?;
    let mut out = Vec::with_capacity(collected.len());
    for (key, value) in collected {
        let raw = value.into_string().map_err(|e| ConfigError::Env {
            var: var_name(&key),
            key: Some(key.clone()),
            message: one_line(&e.to_string()),
        })?;
        out.push((key, toml_literal(&raw)));
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

/// An environment value as TOML would read it, or as a plain string when it is not TOML.
fn toml_literal(raw: &str) -> toml::Value {
    match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) if t.len() == 1 => t.remove("v").unwrap_or_else(|| raw.into()),
        _ => toml::Value::String(raw.to_owned()),
    }
}

/// How imcd spells the variable for a dotted key (the user may have used another case).
fn var_name(key: &str) -> String {
    format!("{ENV_PREFIX}_{}", key.replace('.', "__").to_uppercase())
}

fn insert(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), ConfigError> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().unwrap_or_default();
    let mut here = table;
    let mut walked = String::new();
    for part in parts {
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(part);
        let entry = here
            .entry(part.to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        here = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(ConfigError::Env {
                    var: var_name(key),
                    key: Some(key.to_owned()),
                    message: format!("{walked} is a value, not a section"),
                })
            }
        };
    }
    here.insert(last.to_owned(), value);
    Ok(())
}

/// Names the variable whose key the error is about: the longest override key that is the
/// error's path or contains it (an unknown key's error points at its section).
fn env_error(
    env_vars: &[(String, toml::Value)],
    e: serde_path_to_error::Error<toml::de::Error>,
) -> ConfigError {
    let path = dotted(e.path()).unwrap_or_default();
    let message = one_line(e.inner().message());
    let culprit = env_vars
        .iter()
        .map(|(k, _)| k)
        .filter(|k| *k == &path || path.is_empty() || k.starts_with(&format!("{path}.")))
        .max_by_key(|k| k.len());
    match culprit {
        Some(key) => ConfigError::Env {
            var: var_name(key),
            key: Some(key.clone()),
            message,
        },
        None => ConfigError::invalid(path, message),
    }
}

fn dotted(path: &serde_path_to_error::Path) -> Option<String> {
    let s = path.to_string();
    (s != ".").then_some(s)
}
