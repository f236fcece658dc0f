//! `esd-replay options-json` (hidden): every command and each of its options and positionals as
//! JSON, read from clap's own definition, so tests can sweep options nobody listed by hand.

use std::process::ExitCode;

use clap::CommandFactory;
use serde::Serialize;

#[derive(Serialize)]
struct CommandInfo {
    /// The words that name the command, e.g. `["import", "etsm"]`.
    path: Vec<String>,
    args: Vec<ArgInfo>,
}

#[derive(Serialize)]
struct ArgInfo {
    id: String,
    long: Option<String>,
    short: Option<char>,
    value_names: Vec<String>,
    takes_value: bool,
    /// clap's hint: `AnyPath` for `PathBuf` values.
    value_hint: String,
    possible_values: Vec<String>,
    default: Vec<String>,
    is_positional: bool,
    required: bool,
    hidden: bool,
}

fn arg_info(arg: &clap::Arg) -> ArgInfo {
    let takes_value = arg.get_num_args().is_some_and(|n| n.takes_values());
    ArgInfo {
        id: arg.get_id().to_string(),
        long: arg.get_long().map(str::to_owned),
        short: arg.get_short(),
        value_names: arg
            .get_value_names()
            .unwrap_or_default()
            .iter()
            .map(ToString::to_string)
            .collect(),
        takes_value,
        value_hint: format!("{:?}", arg.get_value_hint()),
        possible_values: if takes_value {
            arg.get_possible_values()
                .iter()
                .map(|v| v.get_name().to_owned())
                .collect()
        } else {
            Vec::new()
        },
        default: arg
            .get_default_values()
            .iter()
            .map(|v| v.to_string_lossy().into_owned())
            .collect(),
        is_positional: arg.is_positional(),
        required: arg.is_required_set(),
        hidden: arg.is_hide_set(),
    }
}

/// The leaf commands under `cmd` (a command with subcommands is listed through them), except
/// this one and clap's `help`, with their arguments less clap's `--help` and `--version`.
fn collect(cmd: &clap::Command, path: &mut Vec<String>, out: &mut Vec<CommandInfo>) {
    if cmd.has_subcommands() {
        for sub in cmd.get_subcommands() {
            if matches!(sub.get_name(), "options-json" | "help") {
                continue;
            }
            path.push(sub.get_name().to_owned());
            collect(sub, path, out);
            path.pop();
        }
        return;
    }
    out.push(CommandInfo {
        path: path.clone(),
        args: cmd
            .get_arguments()
            .filter(|a| !matches!(a.get_id().as_str(), "help" | "version"))
            .map(arg_info)
            .collect(),
    });
}

pub fn run() -> anyhow::Result<ExitCode> {
    let mut cmd = super::Cli::command();
    // Builds the definition clap parses with (the `--help`/`--version` flags are added).
    cmd.build();
    let mut commands = Vec::new();
    collect(&cmd, &mut Vec::new(), &mut commands);
    println!("{}", serde_json::to_string_pretty(&commands)?);
    Ok(ExitCode::SUCCESS)
}
