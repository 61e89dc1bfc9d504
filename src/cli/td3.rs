//! `bench td3`: prints TD3 update throughput and a 2000-step training's wall time.

use anyhow::Result;
use clap::Args;

/// Arguments of `stackplay bench td3`.
#[derive(Debug, Args)]
pub struct BenchTd3Args {
    /// Print JSON `{"updates_per_s", "train_2000_s"}` instead of a readable line.
    #[arg(long)]
    pub json: bool,
}

/// Runs the benchmark and prints its figures.
pub fn run_bench_td3(args: BenchTd3Args) -> Result<()> {
    let b = stackplay::bench::td3::bench_td3()?;
    if args.json {
        println!("{}", serde_json::to_string(&b)?);
    } else {
        println!(
            "TD3 (batch 100, 400-300): {:.0} gradient updates/s; 2000-step training (learning_starts 100): {:.2} s",
            b.updates_per_s, b.train_2000_s
        );
    }
    Ok(())
}
