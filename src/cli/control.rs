//! `xtiond get` / `xtiond set`: parameters of a running daemon over its control service.

use std::time::Duration;
use xtiond_client::client::{get_parameter, set_parameters, ControlError};

#[derive(clap::Args)]
pub struct GetArgs {
    /// Dotted keys (e.g. `segment.voxel_leaf classify.threshold`); none = the whole
    /// configuration. One key prints its value; several print `key = value` lines, all read
    /// from the same configuration version.
    pub keys: Vec<String>,
    #[command(flatten)]
    pub daemon: super::args::DaemonArgs,
}

#[derive(clap::Args)]
pub struct SetArgs {
    /// `key=value` assignments, applied together from the next frame (all or nothing).
    #[arg(required = true)]
    pub assignments: Vec<String>,
    #[command(flatten)]
    pub daemon: super::args::DaemonArgs,
}

pub fn get(a: GetArgs) -> anyhow::Result<()> {
    // The control service alone: a daemon whose clients hold every subscriber slot still
    // answers.
    let ipc = a.daemon.resolve()?;
    if a.keys.len() <= 1 {
        let text = get_parameter(
            &ipc,
            a.keys.first().map(String::as_str),
            Duration::from_secs(3),
        )
        .map_err(said)?;
        println!("{}", text.trim_end());
        return Ok(());
    }
    // Several keys: the whole configuration in one request (one version), then each key.
    let text = get_parameter(&ipc, None, Duration::from_secs(3)).map_err(said)?;
    for (k, v) in pick_keys(&text, &a.keys)? {
        println!("{k} = {v}");
    }
    Ok(())
}

/// The values of dotted `keys` in a TOML configuration text, in the order asked, or an error
/// naming every key it lacks (then nothing is printed).
pub fn pick_keys(toml_text: &str, keys: &[String]) -> anyhow::Result<Vec<(String, String)>> {
    let root: toml::Table = toml::from_str(toml_text)
        .map_err(|e| anyhow::anyhow!("the daemon's configuration is not TOML: {e}"))?;
    let root = toml::Value::Table(root);
    let mut out = Vec::new();
    let mut unknown = Vec::new();
    for k in keys {
        let v = k
            .split('.')
            .try_fold(&root, |v, part| v.get(part))
            .filter(|_| !k.is_empty());
        match v {
            Some(v) => out.push((k.clone(), v.to_string())),
            None => unknown.push(format!("`{k}`")),
        }
    }
    if !unknown.is_empty() {
        anyhow::bail!(
            "unknown config key{} {}",
            if unknown.len() > 1 { "s" } else { "" },
            unknown.join(", ")
        );
    }
    Ok(out)
}

pub fn set(a: SetArgs) -> anyhow::Result<()> {
    // A change is checked before it is accepted (model files loaded, a frame tried): allow
    // for the daemon's deadlines.
    match set_parameters(
        &a.daemon.resolve()?,
        &a.assignments,
        Duration::from_secs(15),
    ) {
        Ok(applied) => {
            print!("{}", applied.reply);
            Ok(())
        }
        Err(ControlError::Refused(r)) => anyhow::bail!("refused, nothing changed: {r}"),
        Err(e) => Err(e.into()),
    }
}

/// A refusal as the daemon worded it; any other error as it is.
fn said(e: ControlError) -> anyhow::Error {
    match e {
        ControlError::Refused(r) => anyhow::anyhow!("{r}"),
        e => e.into(),
    }
}
