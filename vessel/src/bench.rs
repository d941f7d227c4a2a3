//! `vessel bench`: placeholder until the rows are written.
/// Flags.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// One JSON object per row.
    #[arg(long)]
    pub json: bool,
}
/// Run.
pub async fn run(_args: BenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("not yet")
}
