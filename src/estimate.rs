//! Resource plans of each subcommand: the [`Budget`] of a job, from the numbers a user typed,
//! checked against [`crate::budget::Limits`] before any allocation or output file. The
//! generic parts (budgets, limits, sizes) are [`crate::budget`]'s; this module knows the
//! stages (fields, meshes, searches, atoms, renders) and sits above them.

use crate::budget::*;
use crate::grid::Domain;

/// Bytes per sample of each field format: 4 for the binary ones, 13 for the text of `.cube`.
pub fn field_bytes_per_sample(format: crate::field::FieldFormat) -> u64 {
    use crate::field::FieldFormat::*;
    match format {
        Npy | Vti | Raw => 4,
        Cube => 13,
    }
}

/// The least bytes each atom takes in a format (its coordinates at their narrowest): the
/// estimate of an atom file's size is never above what is written.
pub fn atom_bytes(format: crate::atoms::AtomFormat) -> u64 {
    use crate::atoms::AtomFormat::*;
    match format {
        Extxyz => 28,
        Lammps => 32,
        Cif => 38,
        Poscar => 30,
        Pdb => 81,
    }
}

/// Bytes per vertex of a mesh in memory with normals and owner keys: position, normal, key.
pub const VERTEX_BYTES: u64 = 12 + 12 + 8;

/// Bytes per triangle of a mesh in memory: three u32 indices.
pub const TRIANGLE_BYTES: u64 = 12;

/// `eval`: a field of `domain` streamed in tiles of `tile_samples` samples into `format`.
pub fn eval(domain: &Domain, tile_samples: u64, format: crate::field::FieldFormat) -> Budget {
    let samples = domain.len();
    let tile = tile_samples.clamp(1, samples.max(1));
    Budget::new("`eval`", "lower --cells, --res or --tile-mib")
        .memory("samples per tile", tile, EVAL_BYTES_PER_TILE_SAMPLE)
        // A tile cut across a row is at least a quarter full (two floors of at most a half):
        // four times the even split.
        .memory(
            "tiles listed (at most)",
            samples.div_ceil(tile).saturating_mul(4),
            TILE_BYTES,
        )
        .disk("samples", samples, field_bytes_per_sample(format))
        .disk("header (at most)", 1, HEADER_BYTES)
}

/// Bytes per lattice point of marching cubes' working memory (the scratch of
/// [`crate::mesh::mc`]): the inside bit, the mask, the case and two u32 vertex indices.
pub const MC_SCRATCH_BYTES_PER_SAMPLE: u64 = 1 + 1 + 1 + 4 + 4;

/// The lattice points of one slab of `mesh` (at least two planes, whatever the budget), and the
/// domain of its cubes.
fn mesh_slab(domain: &Domain, tile_samples: u64) -> (u64, Domain) {
    let [x, y, z] = domain.shape();
    let plane = y.saturating_add(1).saturating_mul(z.saturating_add(1));
    let planes = (tile_samples / plane.max(1)).clamp(2, x.saturating_add(1));
    let slab = Domain {
        cells: [1, domain.cells[1], domain.cells[2]],
        res: [(planes - 1).min(u32::MAX as u64) as u32, domain.res[1], domain.res[2]],
    };
    (planes.saturating_mul(plane), slab)
}

/// How to make a mesh job smaller.
const MESH_SMALLER: &str = "lower --res or --tile-mib";

/// `mesh`, up front: slabs of about `tile_samples` lattice points, each meshed while the last
/// is written, so three slab meshes are held at once (made, queued, written); each slab's mesh
/// estimated ([`mesh_estimate`]) and checked exactly later ([`mesh_counted`]). The output's
/// size is not planned: it depends on the surface; a full disk fails the write and removes the
/// temporary file.
pub fn mesh(domain: &Domain, tile_samples: u64, caps: bool) -> Budget {
    let (_, slab) = mesh_slab(domain, tile_samples);
    let m = mesh_estimate(&slab, caps);
    let m = crate::mesh::MeshCount {
        vertices: m.vertices,
        triangles: m.triangles,
    };
    mesh_with(domain, tile_samples, m, "estimated; counted exactly after sampling")
}

/// `mesh`, once a slab is sampled and counted: [`mesh`] with the slab meshes at three times
/// the largest slab's exact counts (the buffers passed between mesher and writer keep the
/// capacity of the largest slab they held).
pub fn mesh_counted(domain: &Domain, tile_samples: u64, counts: &crate::mesh::MeshCounts) -> Budget {
    mesh_with(
        domain,
        tile_samples,
        counts.largest,
        "counted after sampling, largest slab",
    )
}

/// The parts of [`mesh`], with one slab mesh's counts and how they were found.
fn mesh_with(domain: &Domain, tile_samples: u64, slab_mesh: crate::mesh::MeshCount, how: &str) -> Budget {
    let (points, _) = mesh_slab(domain, tile_samples);
    Budget::new("`mesh`", MESH_SMALLER)
        .memory("lattice points per slab", points, MESH_BYTES_PER_SAMPLE)
        .memory(
            format!("vertices of 3 slab meshes ({how})"),
            slab_mesh.vertices.saturating_mul(3),
            VERTEX_BYTES,
        )
        .memory(
            format!("triangles of 3 slab meshes ({how})"),
            slab_mesh.triangles.saturating_mul(3),
            TRIANGLE_BYTES,
        )
}

/// Bytes per vertex `analyze` holds: position and key, and in the welded copy a map entry and
/// a union-find parent.
pub const ANALYZE_VERTEX_BYTES: u64 = 12 + 8 + 24 + 4;

/// Bytes per triangle `analyze` holds: the mesh's, the walls' and the welded triangles, and 1.5
/// edges each in the edge map.
pub const ANALYZE_TRIANGLE_BYTES: u64 = 3 * TRIANGLE_BYTES + 30;

/// How to make an analysis smaller.
const ANALYZE_SMALLER: &str = "lower --cells or --res";

/// `analyze`, up front: every lattice point of `domain` sampled at once with marching cubes'
/// scratch, and the capped solid's mesh in memory with owner keys and the welded copy the
/// topology is counted on, estimated ([`mesh_estimate`]) and checked exactly after sampling
/// ([`analyze_counted`]); with `volume_fraction` (`--volume-fraction`) also the sorted copy of
/// the samples its bisection is bracketed from.
pub fn analyze(domain: &Domain, volume_fraction: bool) -> Budget {
    let m = mesh_estimate(domain, true);
    let m = crate::mesh::MeshCount {
        vertices: m.vertices,
        triangles: m.triangles,
    };
    analyze_with(domain, volume_fraction, m, "estimated; counted exactly after sampling")
}

/// `analyze`, once the samples exist: [`analyze`] with the mesh's exact counts.
pub fn analyze_counted(domain: &Domain, volume_fraction: bool, mesh: crate::mesh::MeshCount) -> Budget {
    analyze_with(domain, volume_fraction, mesh, "counted after sampling")
}

/// The parts of [`analyze`], with the mesh's counts and how they were found.
fn analyze_with(domain: &Domain, volume_fraction: bool, mesh: crate::mesh::MeshCount, how: &str) -> Budget {
    let sorted = if volume_fraction { lattice_points(domain) } else { 0 };
    Budget::new("`analyze`", ANALYZE_SMALLER)
        .memory(
            "lattice points (samples and scratch)",
            lattice_points(domain),
            4 + MC_SCRATCH_BYTES_PER_SAMPLE,
        )
        .memory(format!("vertices ({how})"), mesh.vertices, ANALYZE_VERTEX_BYTES)
        .memory(format!("triangles ({how})"), mesh.triangles, ANALYZE_TRIANGLE_BYTES)
        .memory("lattice points sorted for --volume-fraction", sorted, 4)
}

/// Bytes per sample of a foci search: the field and its Laplacian in f64, and the flags of the
/// candidate search (measured: about 8 at `--res 256` for a cosine sum, whose Laplacian is
/// exact, and about 16 for other fields, which hold φ and its finite-difference Laplacian).
/// Foci are searched over one cell: `res`³ samples.
pub const FOCI_BYTES_PER_SAMPLE: u64 = 32;

/// Bytes per sample of a search for loci by intersection: Eq. 7 in f64 over the functions'
/// common period, `(period · res)` samples along each axis (measured: 8.0 at `--res 128` over
/// a period of 2×2×2 cells and at `--res 96` over 4×4×4).
pub const INTERSECT_BYTES_PER_SAMPLE: u64 = 12;

/// Bytes per sample of a search for loci by modulation, with its curves: two f64 fields and
/// the crossing points of the tetrahedra's faces, over the functions' common period,
/// `(period · res + 1)` samples along each axis (measured: 876 to 952 at `--res` 32 and 64,
/// over periods of 1×1×1 and 2×2×2 cells).
pub const MODULATION_BYTES_PER_SAMPLE: u64 = 1280;

/// What an `[atoms]` search holds at its peak: its samples and the bytes each costs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SearchCost {
    /// Samples of the search grid: over one cell for foci, over the functions' common period
    /// for loci.
    pub samples: u64,
    /// Bytes held per sample ([`FOCI_BYTES_PER_SAMPLE`], [`INTERSECT_BYTES_PER_SAMPLE`],
    /// [`MODULATION_BYTES_PER_SAMPLE`]).
    pub bytes_per_sample: u64,
    /// The cells per axis the grid spans: `[1, 1, 1]` for foci, the functions' common period
    /// for loci.
    pub period: [u32; 3],
    /// Samples per cell edge.
    pub res: u32,
}

impl SearchCost {
    /// Bytes at the peak, saturating.
    pub fn bytes(&self) -> u64 {
        self.samples.saturating_mul(self.bytes_per_sample)
    }
}

/// The costliest search of `model`'s `[atoms]` section at `res` samples per cell edge (sets are
/// searched one after another: the one with the largest peak); a model without one costs a
/// foci search. Loci are searched over the functions' common period ([`crate::atoms::loci::period`],
/// read from the surfaces' terms, without sampling), which can be 8 cells along each axis.
///
/// # Errors
/// [`crate::atoms::loci::LociError::NoPeriod`] when the surfaces of a loci search have no
/// common period: the search itself would fail with it.
pub fn search_cost(model: &crate::Model, res: u32) -> Result<SearchCost, crate::atoms::loci::LociError> {
    use crate::model::AtomsSpec::{self, *};
    fn one(model: &crate::Model, spec: &AtomsSpec, res: u32) -> Result<SearchCost, crate::atoms::loci::LociError> {
        let period_of = |surfaces: &[usize; 3]| {
            let s: Vec<_> = surfaces.iter().filter_map(|&i| model.surfaces.get(i)).collect();
            crate::atoms::loci::period(&s)
        };
        // Both loci searches sample at least 4 a cell edge.
        let edges = |period: [u32; 3], extra: u64| period.map(|p| (p as u64).saturating_mul(res.max(4) as u64) + extra);
        Ok(match spec {
            Foci { .. } => foci_cost(res),
            // Mapped, not searched: no samples.
            Tiling { .. } => SearchCost {
                samples: 0,
                bytes_per_sample: 0,
                period: [1; 3],
                res,
            },
            Intersect { surfaces, .. } => {
                let period = period_of(surfaces)?;
                SearchCost {
                    samples: product(edges(period, 0)),
                    bytes_per_sample: INTERSECT_BYTES_PER_SAMPLE,
                    period,
                    res,
                }
            }
            // One sample more than the period along each axis closes the grid.
            Modulation { surfaces, .. } => {
                let period = period_of(surfaces)?;
                SearchCost {
                    samples: product(edges(period, 1)),
                    bytes_per_sample: MODULATION_BYTES_PER_SAMPLE,
                    period,
                    res,
                }
            }
            Sets(sets) => {
                let mut worst: Option<SearchCost> = None;
                for set in sets {
                    let c = one(model, set, res)?;
                    if worst.is_none_or(|w| c.bytes() > w.bytes()) {
                        worst = Some(c);
                    }
                }
                worst.unwrap_or_else(|| foci_cost(res))
            }
        })
    }
    fn foci_cost(res: u32) -> SearchCost {
        SearchCost {
            samples: product([res as u64; 3]),
            bytes_per_sample: FOCI_BYTES_PER_SAMPLE,
            period: [1; 3],
            res,
        }
    }
    match &model.atoms {
        None => Ok(foci_cost(res)),
        Some(spec) => one(model, spec, res),
    }
}

/// The part of a plan that a search of `cost` holds: "search samples (the functions' common
/// period of 4×4×4 cells, 64 a cell edge)".
fn search_part(b: Budget, cost: &SearchCost) -> Budget {
    let p = cost.period;
    let what = if p == [1; 3] {
        format!("search samples (one cell, {} a cell edge)", cost.res)
    } else {
        format!(
            "search samples (the functions' common period of {}×{}×{} cells, {} a cell edge)",
            p[0], p[1], p[2], cost.res
        )
    };
    b.memory(what, cost.samples, cost.bytes_per_sample)
}

/// `atoms`, before the search: the search grid of `search` ([`search_cost`]), and a
/// supercell of `cells` with at least one atom a cell, written as `format` (the basis is not
/// known yet).
pub fn atom_search(search: &SearchCost, cells: [u32; 3], format: crate::atoms::AtomFormat) -> Budget {
    let atoms = product(cells.map(u64::from));
    search_part(Budget::new("`atoms`", "lower --res or --cells"), search)
        .memory(
            "blocks of atoms listed (one atom a cell, at least)",
            atoms.div_ceil(1 << 15),
            8,
        )
        .disk("atoms (one a cell, at least)", atoms, atom_bytes(format))
}

/// Bytes of one site of a basis ([`crate::atoms::Site`]).
pub const SITE_BYTES: u64 = 32;

/// `atoms`, after the search: the sites of `crystal`, bonds shorter than `cutoff`
/// (each bridged by a new site with `bridge`), replicated over `cells` and written as `format`.
/// The writer formats blocks of atoms in parallel and keeps a list of them.
pub fn atoms(
    crystal: &crate::atoms::Crystal,
    cutoff: Option<f64>,
    bridge: bool,
    cells: [u32; 3],
    format: crate::atoms::AtomFormat,
) -> Budget {
    let sites = crystal.sites.len() as u64;
    let bonds = cutoff.map_or(0, |c| estimate_bonds(sites, cell_volume(&crystal.cell), c));
    let basis = if bridge { sites.saturating_add(bonds) } else { sites };
    let atoms = basis.saturating_mul(product(cells.map(u64::from)));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get() as u64);
    let mut b = Budget::new("`atoms`", "lower --cells (or the --bonds cutoff)")
        .memory(
            "bonds (estimated from the cutoff and the density of sites)",
            bonds,
            BOND_BYTES,
        )
        .memory("basis sites", basis, SITE_BYTES)
        .memory("blocks of atoms listed", atoms.div_ceil(1 << 15), 8)
        .memory(
            "atoms formatted at once",
            (1u64 << 15).saturating_mul(4 * threads).min(atoms),
            48,
        )
        .disk("atoms", atoms, atom_bytes(format))
        .disk("header (at most)", 1, HEADER_BYTES);
    if bridge {
        b.smaller = "lower --cells or the --bonds cutoff".into();
    }
    b
}

/// What `render` draws, for [`render`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderJob {
    /// Image width and height, pixels.
    pub size: (u32, u32),
    /// The domain of the surface mesh, when one is drawn.
    pub surface: Option<Domain>,
    /// Copies of the surface's cell drawn (`--surface-cells`).
    pub surface_repeats: [u32; 3],
    /// Cells of the lattice (`--cells` with an [atoms] section).
    pub lattice: Option<[u32; 3]>,
    /// The search for the lattice's sites ([`search_cost`]), when there is a lattice.
    pub search: Option<SearchCost>,
    /// The image file's format.
    pub format: crate::render::ImageFormat,
    /// Bytes of the file of polylines drawn as tubes (`--lines`), 0 without one.
    pub lines_file: u64,
}

/// The most bytes of deflate's stored block, which the PNG encoder falls back to when its
/// compression would be larger.
const STORED_BLOCK: u64 = 65_535;

/// The most bytes of one PNG `IDAT` chunk's data (the encoder's split).
const IDAT_CHUNK: u64 = (1 << 31) - 1;

/// The most bytes a baseline JPEG spends on one 8×8 block of one component: 64 symbols (the
/// DC difference, then each AC coefficient or a zero run; an end of block stands for at least
/// one zero) of at most a 16-bit Huffman code and 11 bits of magnitude, every byte doubled by
/// stuffing (an `FF` is written `FF 00`).
pub const JPEG_BLOCK_BYTES: u64 = 2 * (64 * (16 + 11u64)).div_ceil(8);

/// The image file's bytes, at most, beyond [`HEADER_BYTES`] (signature, `IHDR`, `IEND`, the
/// zlib header and checksum; JFIF's markers and tables): for PNG, each row of 4 bytes a pixel
/// (RGBA, RGB when opaque) and its filter byte, a stored block's 5-byte header every 64 KiB
/// and a chunk's 12 bytes every 2 GiB; for JPEG (three components, no subsampling), three 8×8
/// blocks per 64 pixels, the edges padded, at [`JPEG_BLOCK_BYTES`] each.
fn image_parts(b: Budget, format: crate::render::ImageFormat, (w, h): (u32, u32)) -> Budget {
    let (w, h) = (w as u64, h as u64);
    match format {
        crate::render::ImageFormat::Png => {
            let raw = h.saturating_mul(w.saturating_mul(4).saturating_add(1));
            let blocks = raw.div_ceil(STORED_BLOCK).max(1);
            let chunks = raw.saturating_add(blocks.saturating_mul(5)).div_ceil(IDAT_CHUNK).max(1);
            b.disk(
                "PNG rows (a filter byte and 4 B a pixel)",
                h,
                w.saturating_mul(4).saturating_add(1),
            )
            .disk("deflate stored blocks (at most)", blocks, 5)
            .disk("PNG data chunks (at most)", chunks, 12)
        }
        crate::render::ImageFormat::Jpeg => b.disk(
            "JPEG 8×8 blocks, 3 a block of pixels (at most)",
            w.div_ceil(8).saturating_mul(h.div_ceil(8)).saturating_mul(3),
            JPEG_BLOCK_BYTES,
        ),
    }
}

/// Bytes per pixel of a render: the RGBA image, its readback and the PNG encoder's copy.
pub const PIXEL_BYTES: u64 = 12;

/// Bytes per surface copy the renderer holds: one copy's shift, for the surface's bounds.
pub const RENDER_CELL_BYTES: u64 = 24;

/// Host memory a lattice render holds per cell along the lattice's longest edge, measured
/// with the CPU adapter (lavapipe) at 40 to 300 cells: its culling passes, their queries and
/// command buffers grow with the edge (4.5 MiB a cell at 40, 3.1 at 300), not with the cells'
/// count.
pub const RENDER_BYTES_PER_EDGE_CELL: u64 = 5 << 20;

/// Host memory of the render device, its pipelines and fixed buffers, measured with lavapipe.
pub const RENDER_DEVICE_BYTES: u64 = 128 << 20;

/// Host memory a render's polylines take per byte of their OBJ file, at most: an index of an
/// `l` record takes 2 bytes or more, and its point is held parsed (24 bytes, and 8 for the
/// index), as a ball and a segment for the device (32 and 64) and once more for framing (24).
pub const RENDER_BYTES_PER_LINE_FILE_BYTE: u64 = 80;

/// How to make a render smaller.
const RENDER_SMALLER: &str = "lower --size, --res, --cells or --surface-cells";

/// Bytes per vertex of a render's surface mesh: position and normal.
pub const RENDER_VERTEX_BYTES: u64 = 24;

/// `render`, up front: the device, the image, the surface's mesh (estimated, see
/// [`render_surface`]), the surface copies, the lattice's culling passes, the search for the
/// lattice's sites and the polylines (by their file's size). The surface is checked again with its exact counts after sampling
/// ([`render_counted`]).
pub fn render(job: &RenderJob) -> Budget {
    let m = job.surface.map(|d| {
        let e = mesh_estimate(&d, false);
        let e = crate::mesh::MeshCount {
            vertices: e.vertices,
            triangles: e.triangles,
        };
        (e, "estimated; counted exactly after sampling")
    });
    render_with(job, m)
}

/// `render`, once the surface is sampled and counted: [`render`] with the surface's exact
/// counts (the whole mesh so far; its slabs are no larger).
pub fn render_counted(job: &RenderJob, counts: &crate::mesh::MeshCounts) -> Budget {
    render_with(job, Some((counts.total, "counted after sampling")))
}

/// The surface's vertices and triangles as a render holds them at the peak, for `mesh` of
/// them: the mesh grows slab by slab (up to twice its size in capacity) while up to three slab
/// meshes are in flight, and its triangles are copied once more into the renderer's indices.
pub fn render_surface(mesh: crate::mesh::MeshCount) -> crate::mesh::MeshCount {
    crate::mesh::MeshCount {
        vertices: mesh.vertices.saturating_mul(5),
        triangles: mesh.triangles.saturating_mul(6),
    }
}

fn render_with(job: &RenderJob, surface: Option<(crate::mesh::MeshCount, &str)>) -> Budget {
    let pixels = job.size.0 as u64 * job.size.1 as u64;
    let mut b = Budget::new("`render`", RENDER_SMALLER)
        .memory("device (pipelines, fixed buffers)", 1, RENDER_DEVICE_BYTES)
        .memory("pixels", pixels, PIXEL_BYTES);
    b = image_parts(b, job.format, job.size).disk("header (at most)", 1, HEADER_BYTES);
    if let Some((m, how)) = surface {
        let held = render_surface(m);
        b = b
            .memory(
                format!("surface vertices ({how}; ×5 held)"),
                held.vertices,
                RENDER_VERTEX_BYTES,
            )
            .memory(
                format!("surface triangles ({how}; ×6 held)"),
                held.triangles,
                TRIANGLE_BYTES,
            )
            .memory(
                "surface copies",
                product(job.surface_repeats.map(u64::from)),
                RENDER_CELL_BYTES,
            );
    }
    if let Some(cells) = job.lattice {
        let edge = cells.iter().copied().max().unwrap_or(1) as u64;
        b = b.memory("lattice cells along the longest edge", edge, RENDER_BYTES_PER_EDGE_CELL);
    }
    if let Some(search) = &job.search {
        b = search_part(b, search);
    }
    if job.lines_file > 0 {
        b = b.memory(
            "polylines (per byte of their file, at most)",
            job.lines_file,
            RENDER_BYTES_PER_LINE_FILE_BYTE,
        );
    }
    b
}

/// `eval --at`: `points` points read from a file (f64 coordinates), `values_per_point` f64
/// values each held and written (1, or 4 with the gradient), and on the GPU one batch of f32
/// coordinates and results on the host.
pub fn eval_points(points: u64, values_per_point: u64) -> Budget {
    Budget::new("`eval --at`", "evaluate fewer points at once (split the points file)")
        .memory("points", points, POINT_BYTES)
        .memory("values", points.saturating_mul(values_per_point), 8)
        .memory(
            "device batch on the host (at most)",
            points.min(POINT_BATCH),
            12 + 4 * values_per_point,
        )
        .disk("values", points.saturating_mul(values_per_point), 8)
        .disk("header (at most)", 1, HEADER_BYTES)
}

/// Bytes per sample of a fit: the f32 values, their f64 copy, the half spectrum, the FFT's
/// scratch and the list of ±k pairs it ranks (measured: 59 to 60 at 96³ to 200³ samples of
/// one cell, 26 at 100³ over 2×2×2 cells, where fewer pairs are on the lattice).
pub const FIT_BYTES_PER_SAMPLE: u64 = 80;

/// `fit`: a file of `file_bytes` bytes read whole, and a field of `samples` samples fitted
/// ([`FIT_BYTES_PER_SAMPLE`]).
pub fn fit(samples: u64, file_bytes: u64) -> Budget {
    Budget::new(
        "`fit`",
        "fit a coarser field (e.g. from `cand-gpu eval` with a lower --res)",
    )
    .memory("file bytes (read whole)", file_bytes, 1)
    .memory("samples", samples, FIT_BYTES_PER_SAMPLE)
}
