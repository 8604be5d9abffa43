//! A program's man page(s) and shell completions, written from its clap definition so that
//! they cannot drift from the real options. `scripts/package` runs each program with the hidden
//! `--generate-docs DIR` (`imcctl generate-docs DIR`) after building it.
//!
//! DIR receives `man/NAME.1` (and `man/NAME-SUB.1` for each visible subcommand) and
//! `completions/{NAME.bash,_NAME,NAME.fish}`.

use std::path::Path;

use anyhow::Context;
use clap_complete::Shell;

/// Writes the man pages and completions of `cmd` into `dir`.
pub fn generate(mut cmd: clap::Command, dir: &Path) -> anyhow::Result<()> {
    let man = dir.join("man");
    let completions = dir.join("completions");
    for d in [&man, &completions] {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    cmd.build();
    let name = cmd.get_name().to_string();
    write_man(&cmd, &man.join(format!("{name}.1")))?;
    for sub in cmd
        .get_subcommands()
        .filter(|s| !s.is_hide_set() && s.get_name() != "help")
    {
        let page = format!("{name}-{}", sub.get_name());
        // clap names are &'static str (no "string" feature); this runs once and exits.
        let sub = sub.clone().name(&*Box::leak(page.clone().into_boxed_str()));
        write_man(&sub, &man.join(format!("{page}.1")))?;
    }
    for shell in [Shell::Bash, Shell::Zsh, Shell::Fish] {
        clap_complete::generate_to(shell, &mut cmd, &name, &completions)
            .with_context(|| format!("writing {shell} completions in {}", completions.display()))?;
    }
    Ok(())
}

fn write_man(cmd: &clap::Command, path: &Path) -> anyhow::Result<()> {
    let mut page = Vec::new();
    clap_mangen::Man::new(cmd.clone())
        .render(&mut page)
        .context("rendering the man page")?;
    std::fs::write(path, page).with_context(|| format!("writing {}", path.display()))
}
