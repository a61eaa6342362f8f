//! `xtiond get` / `xtiond set`: parameters of a running daemon over its control service.

use std::time::Duration;
use xtiond::client::Client;

#[derive(clap::Args)]
pub struct GetArgs {
    /// Dotted key (e.g. `segment.voxel_leaf`); none = the whole configuration.
    pub key: Option<String>,
    #[command(flatten)]
    pub ipc: super::watch::IpcArgs,
}

#[derive(clap::Args)]
pub struct SetArgs {
    /// `key=value` assignments, applied together from the next frame (all or nothing).
    #[arg(required = true)]
    pub assignments: Vec<String>,
    #[command(flatten)]
    pub ipc: super::watch::IpcArgs,
}

pub fn get(a: GetArgs) -> anyhow::Result<()> {
    let client = Client::connect(&a.ipc.resolve()?)?;
    let (ok, text) = client.get(a.key.as_deref(), Duration::from_secs(3))?;
    if !ok {
        anyhow::bail!("{text}");
    }
    println!("{}", text.trim_end());
    Ok(())
}

pub fn set(a: SetArgs) -> anyhow::Result<()> {
    let client = Client::connect(&a.ipc.resolve()?)?;
    let (ok, text) = client.set(&a.assignments, Duration::from_secs(3))?;
    if !ok {
        anyhow::bail!("refused, nothing changed: {text}");
    }
    print!("{text}");
    Ok(())
}
