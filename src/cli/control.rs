#[derive(clap::Args)]
pub struct GetArgs {}
#[derive(clap::Args)]
pub struct SetArgs {}

pub fn get(_a: GetArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
pub fn set(_a: SetArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
