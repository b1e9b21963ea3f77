//! `cand-gpu eval`'s options, shared by the grid and points forms (`eval.rs`) and the Zarr
//! form (`eval_zarr.rs`).

use super::args::{triple, Common};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
#[command(after_long_help = AT_HELP)]
pub struct Args {
    /// The model file (TOML).
    pub file: PathBuf,
    /// Cells along x, y, z: `2` means 2,2,2 [default: 1].
    #[arg(long, value_parser = triple, value_name = "N|N1,N2,N3")]
    pub cells: Option<[u32; 3]>,
    /// Samples per cell edge: `64`, or one per axis, `64,64,32` [default: 64].
    #[arg(long, value_parser = triple, value_name = "N|N1,N2,N3")]
    pub res: Option<[u32; 3]>,
    /// Evaluate at the points of this .npy file instead of on a grid: a float64 (or float32)
    /// array of shape (n, 3), one row of x, y, z in cell units per point. Writes a float64
    /// .npy of shape (n,): φ at each point. Takes the place of --cells and --res.
    #[arg(long, value_name = "POINTS.npy")]
    pub at: Option<PathBuf>,
    /// With --at: write [φ, ∂φ/∂x, ∂φ/∂y, ∂φ/∂z] per point, shape (n, 4), the derivatives
    /// with respect to cell units.
    #[arg(long)]
    pub gradient: bool,
    /// Output file; the format follows the extension: .npy, .vti (ParaView), .cube (VESTA, VMD),
    /// .raw, or .zarr (a Zarr v3 store, a directory: Python's zarr and dask read it). With --at:
    /// a .npy file.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Zarr only: compute part I of N (numbered from 1, e.g. 3/8), a slab of whole shards, and
    /// write just its shards. Every part must get the same model, --cells, --res and
    /// --tile-mib; `cand-gpu parts` prints the commands. Rerunning a part rewrites the same bytes.
    #[arg(long, value_name = "I/N")]
    pub part: Option<String>,
    /// Zarr only: write the store's metadata (zarr.json) and no samples, before the parts run
    /// (each part also writes it when it is missing, with the same bytes).
    #[arg(long, conflicts_with = "part")]
    pub init: bool,
    /// Largest tile held in memory at once, in MiB of float32 samples. For .zarr it also sets the
    /// shard: one tile is one shard file.
    #[arg(long, default_value_t = 64, value_name = "MIB")]
    pub tile_mib: u64,
    #[command(flatten)]
    pub common: Common,
}

/// The long help's example of `--at`.
const AT_HELP: &str = "\
Points instead of a grid (--at):
  python3 -c \"import numpy as np; np.save('pts.npy', np.random.rand(1000, 3))\"
  cand-gpu eval examples/gyroid.toml --at pts.npy -o phi.npy             # shape (1000,)
  cand-gpu eval examples/gyroid.toml --at pts.npy --gradient -o dphi.npy # shape (1000, 4)
  python3 -c \"import numpy as np; print(np.load('dphi.npy')[:3])\"
Points are in cell units (fractional coordinates; multiply Cartesian positions by the inverse
cell). Values are computed in f64 on the CPU and in f32 on a GPU (--backend), and written as
float64. An empty (0, 3) array gives an empty output. Points with NaN or infinite coordinates,
and fields that are not finite at a point (a pole), are refused with the first row.";
