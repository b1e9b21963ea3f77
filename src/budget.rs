//! Resource plans: what a job will hold in memory and write to disk, estimated before any
//! allocation or output file, and checked against [`Limits`].
//!
//! This module is the generic half, below every stage: budgets, limits, sizes and the
//! estimates of a mesh's size. The plan of each subcommand, which knows the stages' types, is
//! [`crate::estimate`]'s.
//!
//! Every subcommand that computes builds one [`Budget`] from the numbers a user typed (cells,
//! samples per cell, tile size, image size, cutoffs) and the few facts known before the work
//! (sites per cell after a cheap search), then calls [`Budget::check`]. A plan is plain data:
//! a list of [`Part`]s, each a count times a size, summed with saturating arithmetic, so that
//! no user number can overflow it and refusing costs microseconds.
//!
//! What the estimates count:
//! - samples: exact, from the [`Domain`] (lattice points where a mesh needs them);
//! - triangles and vertices, in two steps. Up front they are *estimated* ([`mesh_estimate`]):
//!   a smooth surface makes about as many triangles as the squares of its cells' faces
//!   ([`ESTIMATED_TRIS_PER_SQUARE`], [`ESTIMATED_VERTICES_PER_SQUARE`]), never more than the
//!   grid allows ([`mesh_bound`]: [`MAX_TRIS_PER_CUBE`] per cube, three vertices per lattice
//!   point), and caps at the grid's bound. That estimate is not a bound: a surface folded
//!   finer than its cells can have more. So once the samples exist, and before any vertex or
//!   triangle is allocated, marching cubes counts the mesh exactly from its case table
//!   ([`crate::mesh::MeshCount`]: per slab for `mesh`, for the whole grid in `analyze`, for
//!   the surface in `render`, on the CPU and on the GPU alike) and the plan is checked again
//!   with those counts ([`crate::estimate::mesh_counted`], [`crate::estimate::analyze_counted`], [`crate::estimate::render_counted`]), refusing
//!   in the same words. Mesh vectors are then reserved at their exact size with
//!   `try_reserve`, so even memory taken by other programs gives an error, not an abort;
//! - searches for atoms: exact samples, over one cell for foci and over the functions' common
//!   period for loci (up to 8 cells an axis, read from the model: [`crate::estimate::search_cost`]), at a
//!   measured cost per sample;
//! - atoms: exact, sites × cells; output bytes per atom are a lower estimate per format;
//! - bonds: from the cutoff and the density of sites ([`estimate_bonds`]);
//! - images: exact, width × height pixels; the file at most what the encoder can write (PNG's
//!   stored rows with their filter bytes, block and chunk headers; JPEG's costliest 8×8 blocks).
//!
//! The memory limit defaults to [`MEMORY_FRACTION`] of the least of physical memory (`MemTotal`
//! in `/proc/meminfo`), the process's cgroup memory limit (a container's, a SLURM job's) and its
//! `RLIMIT_AS`/`RLIMIT_DATA` ([`default_memory`]; [`FALLBACK_MEMORY`] where none can be read),
//! and the refusal says which one it was; the disk limit defaults to the free
//! space of the output's file system (`statvfs`). Both can be set: `--max-memory SIZE`,
//! `--max-disk SIZE`.

use crate::grid::Domain;
use std::fmt;
use std::path::Path;

/// The default memory limit as a fraction of physical memory: three quarters, leaving a
/// quarter to the system and to what the estimates leave out (allocator slack, small buffers).
pub const MEMORY_FRACTION: f64 = 0.75;

/// The memory limit where physical memory cannot be read (no `/proc/meminfo`): 4 GiB.
pub const FALLBACK_MEMORY: u64 = 4 << 30;

/// The most triangles marching cubes makes in one cube (the table's bound,
/// [`crate::mesh::tables::MAX_TRIS`]).
pub const MAX_TRIS_PER_CUBE: u64 = 5;

/// The most cap triangles on one face square of the domain
/// ([`crate::mesh::tables::MAX_CAP_TRIS`]).
pub const MAX_CAP_TRIS_PER_SQUARE: u64 = 3;

/// A resource a job is limited in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resource {
    /// Memory held at the peak.
    Memory,
    /// Bytes written to the output's file system.
    Disk,
}

impl Resource {
    /// The option that sets this limit.
    pub fn flag(self) -> &'static str {
        match self {
            Resource::Memory => "--max-memory",
            Resource::Disk => "--max-disk",
        }
    }
}

/// Where a limit came from, so a refusal can say how it was set.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Origin {
    /// Given on the command line.
    Flag,
    /// [`MEMORY_FRACTION`] of this much physical memory.
    Physical(u64),
    /// [`MEMORY_FRACTION`] of the memory limit of the process's control group: its bytes and
    /// the file it was read from (`memory.max`, or `memory.limit_in_bytes` for cgroup v1).
    Cgroup(u64, String),
    /// [`MEMORY_FRACTION`] of a resource limit of the process (`RLIMIT_AS` or `RLIMIT_DATA`,
    /// the soft one): its bytes and its name.
    ProcessLimit(u64, &'static str),
    /// Physical memory could not be read: [`FALLBACK_MEMORY`].
    Fallback,
    /// The free space of the file system that holds this directory.
    FreeSpace(String),
}

/// One limit: bytes, and how they were chosen.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Limit {
    /// The most bytes allowed.
    pub bytes: u64,
    /// How the limit was set.
    pub origin: Origin,
}

/// The limits a job is checked against.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Memory at the peak.
    pub memory: Limit,
    /// Output bytes; `None` where the free space cannot be read (nothing is checked then).
    pub disk: Option<Limit>,
}

impl Limits {
    /// The limits for a job writing into the directories of `outputs`: `max_memory` or the
    /// default share of memory ([`default_memory`]), `max_disk` or the least free space among the outputs'
    /// file systems (outputs that exist and are not regular files, such as `/dev/stdout`, are
    /// left out).
    pub fn new(max_memory: Option<u64>, max_disk: Option<u64>, outputs: &[&Path]) -> Limits {
        let memory = match max_memory {
            Some(bytes) => Limit {
                bytes,
                origin: Origin::Flag,
            },
            None => default_memory(),
        };
        let disk = match max_disk {
            Some(bytes) => Some(Limit {
                bytes,
                origin: Origin::Flag,
            }),
            None => outputs
                .iter()
                // A device or a pipe (`/dev/stdout`) takes no room on a file system.
                .filter(|p| !std::fs::metadata(p).is_ok_and(|m| !m.is_file()))
                .filter_map(|p| {
                    let dir = output_dir(p);
                    free_space(dir).map(|bytes| Limit {
                        bytes,
                        origin: Origin::FreeSpace(dir.display().to_string()),
                    })
                })
                .min_by_key(|l| l.bytes),
        };
        Limits { memory, disk }
    }

    /// No limit at all (for tests and embedding callers that manage memory themselves).
    pub fn unlimited() -> Limits {
        Limits {
            memory: Limit {
                bytes: u64::MAX,
                origin: Origin::Flag,
            },
            disk: None,
        }
    }
}

/// The default memory limit: [`MEMORY_FRACTION`] of the least of physical memory, the memory
/// limit of the process's control group ([`cgroup_limit`]: a container, a systemd unit, a
/// SLURM job) and its address-space and data limits ([`process_limits`]), so that a plan that
/// passes is not killed for memory by a limit it did not see.
pub fn default_memory() -> Limit {
    let physical = physical_memory().map(|total| (total, Origin::Physical(total)));
    let cgroup = cgroup_limit().map(|(bytes, file)| (bytes, Origin::Cgroup(bytes, file)));
    let process = process_limits()
        .into_iter()
        .map(|(b, name)| (b, Origin::ProcessLimit(b, name)));
    match physical.into_iter().chain(cgroup).chain(process).min_by_key(|c| c.0) {
        Some((total, origin)) => Limit {
            bytes: (total as f64 * MEMORY_FRACTION) as u64,
            origin,
        },
        None => Limit {
            bytes: FALLBACK_MEMORY,
            origin: Origin::Fallback,
        },
    }
}

/// A limit at or past this many bytes is no limit (cgroup v1 writes 2⁶³ less a page for none).
const NO_LIMIT: u64 = 1 << 60;

/// The least memory limit of the control groups that hold this process, in bytes, and the file
/// it was read from; `None` where there is none or it cannot be read (no `/proc`, no cgroup
/// file system, `max` everywhere). Reads `/proc/self/cgroup` and `/proc/self/mountinfo` to find
/// the process's group in each memory hierarchy, then that group's limit and its ancestors'
/// up to the root of the mount ([`cgroup_limit_files`]).
pub fn cgroup_limit() -> Option<(u64, String)> {
    let cgroup = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let mountinfo = std::fs::read_to_string("/proc/self/mountinfo").unwrap_or_default();
    cgroup_limit_files(&cgroup, &mountinfo)
        .into_iter()
        .filter_map(|f| {
            let bytes = parse_cgroup_limit(&std::fs::read_to_string(&f).ok()?)?;
            Some((bytes, f.display().to_string()))
        })
        .min_by_key(|l| l.0)
}

/// A cgroup memory limit file's text in bytes: `None` for `max` (cgroup v2's "no limit"), for
/// cgroup v1's near-2⁶³ "unlimited", and for anything that is not a number.
pub fn parse_cgroup_limit(text: &str) -> Option<u64> {
    let bytes: u64 = text.trim().parse().ok()?;
    (bytes < NO_LIMIT).then_some(bytes)
}

/// The memory limit files that bound a process, from the texts of its `/proc/self/cgroup` and
/// `/proc/self/mountinfo`: for the unified hierarchy (`0::/path`) `memory.max`, for a cgroup
/// v1 hierarchy with the memory controller `memory.limit_in_bytes`, in the process's group and
/// in each ancestor up to the mount's root (a parent's limit holds its children too), the
/// process's own group first. A group outside the mount (a container that sees only its own)
/// is read at the mount point. Without a mount in `mountinfo`, the usual ones:
/// `/sys/fs/cgroup` (v2) and `/sys/fs/cgroup/memory` (v1).
pub fn cgroup_limit_files(cgroup: &str, mountinfo: &str) -> Vec<std::path::PathBuf> {
    // (v2?, mount root, mount point) of each cgroup mount that can limit memory.
    let mut mounts: Vec<(bool, &str, &str)> = Vec::new();
    for line in mountinfo.lines() {
        let fields: Vec<&str> = line.split(' ').collect();
        let Some(dash) = fields.iter().position(|&f| f == "-") else {
            continue;
        };
        let (Some(&root), Some(&point), Some(&fstype)) = (fields.get(3), fields.get(4), fields.get(dash + 1)) else {
            continue;
        };
        let options = fields.get(dash + 3).copied().unwrap_or("");
        match fstype {
            "cgroup2" => mounts.push((true, root, point)),
            "cgroup" if options.split(',').any(|o| o == "memory") => mounts.push((false, root, point)),
            _ => {}
        }
    }
    if !mounts.iter().any(|m| m.0) {
        mounts.push((true, "/", "/sys/fs/cgroup"));
    }
    if !mounts.iter().any(|m| !m.0) {
        mounts.push((false, "/", "/sys/fs/cgroup/memory"));
    }
    let mut files = Vec::new();
    for line in cgroup.lines() {
        let mut parts = line.splitn(3, ':');
        let (Some(id), Some(controllers), Some(path)) = (parts.next(), parts.next(), parts.next()) else {
            continue;
        };
        let v2 = id == "0" && controllers.is_empty();
        if !v2 && !controllers.split(',').any(|c| c == "memory") {
            continue;
        }
        let name = if v2 { "memory.max" } else { "memory.limit_in_bytes" };
        for &(_, root, point) in mounts.iter().filter(|m| m.0 == v2) {
            // The group's path below the mount's root; the mount point itself when the group
            // lies outside it.
            let below = match path.strip_prefix(root.trim_end_matches('/')) {
                Some(rest) if rest.is_empty() || rest.starts_with('/') => rest,
                _ => "",
            };
            let mut dir = std::path::PathBuf::from(point);
            dir.extend(below.split('/').filter(|c| !c.is_empty() && *c != ".." && *c != "."));
            loop {
                files.push(dir.join(name));
                if dir == Path::new(point) || !dir.pop() {
                    break;
                }
            }
        }
    }
    files
}

/// The process's soft address-space and data limits (`RLIMIT_AS`, `RLIMIT_DATA`) in bytes,
/// where set, from `/proc/self/limits`; none where it cannot be read.
pub fn process_limits() -> Vec<(u64, &'static str)> {
    std::fs::read_to_string("/proc/self/limits")
        .map(|t| parse_limits(&t))
        .unwrap_or_default()
}

/// The soft `Max address space` and `Max data size` of a `/proc/self/limits` text, in bytes,
/// as (bytes, `RLIMIT_AS` or `RLIMIT_DATA`); `unlimited` ones are left out.
pub fn parse_limits(text: &str) -> Vec<(u64, &'static str)> {
    let mut out = Vec::new();
    for (label, name) in [("Max address space", "RLIMIT_AS"), ("Max data size", "RLIMIT_DATA")] {
        let soft = text
            .lines()
            .find_map(|l| l.strip_prefix(label))
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|v| v.parse::<u64>().ok());
        if let Some(bytes) = soft.filter(|&b| b < NO_LIMIT) {
            out.push((bytes, name));
        }
    }
    out
}

/// Physical memory in bytes: `MemTotal` of `/proc/meminfo`, or `None` where it cannot be read.
pub fn physical_memory() -> Option<u64> {
    parse_meminfo(&std::fs::read_to_string("/proc/meminfo").ok()?)
}

/// `MemTotal` (kB) of a `/proc/meminfo` text, in bytes.
pub fn parse_meminfo(text: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

/// The directory an output file goes into (`.` for a bare name).
pub fn output_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Bytes free to an unprivileged user on the file system that holds `dir`, or `None` where it
/// cannot be read (a missing directory: the output itself then reports it).
#[cfg(unix)]
pub fn free_space(dir: &Path) -> Option<u64> {
    let s = rustix::fs::statvfs(dir).ok()?;
    Some(s.f_bavail.saturating_mul(s.f_frsize))
}

/// Bytes free on the file system that holds `dir`: not known on this platform.
#[cfg(not(unix))]
pub fn free_space(_dir: &Path) -> Option<u64> {
    None
}

/// A size typed by a user could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{text}` is not a size: give a number of bytes with an optional unit K, M, G or T (powers of 1024), e.g. 8G or 512M")]
pub struct SizeError {
    /// What was typed.
    pub text: String,
}

/// Parses a size such as `8G`, `512M`, `1.5T`, `64k`, `4096` (bytes); units are powers of
/// 1024 and may be followed by `B` or `iB` (`8GiB`, `8GB`).
///
/// # Errors
/// [`SizeError`] for anything else, a negative or non-finite number, or one past 2⁶⁴ bytes.
pub fn parse_size(text: &str) -> Result<u64, SizeError> {
    let err = || SizeError { text: text.to_string() };
    let t = text.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let unit = unit.trim().to_ascii_uppercase();
    let unit = unit
        .strip_suffix("IB")
        .or_else(|| unit.strip_suffix('B'))
        .unwrap_or(&unit);
    let scale: u64 = match unit {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        "T" => 1 << 40,
        _ => return Err(err()),
    };
    let n: f64 = num.parse().map_err(|_| err())?;
    let bytes = n * scale as f64;
    if !bytes.is_finite() || bytes < 0.0 || bytes >= u64::MAX as f64 {
        return Err(err());
    }
    Ok(bytes as u64)
}

/// Bytes in a short human form: `512 B`, `1.5 KiB`, `64.0 MiB`, `1.0 TiB`, `16.0 EiB`.
pub fn human(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    if bytes < 1024 {
        return format!("{bytes} B");
    }
    let mut v = bytes as f64 / 1024.0;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    format!("{v:.1} {}", UNITS[u])
}

/// A count with thousands separators: `1,049,067,596,804`.
fn grouped(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// One line of a plan: `count` things of `each` bytes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Part {
    /// What is counted, in the plural: "samples", "triangles (at most)".
    pub what: String,
    /// How many.
    pub count: u64,
    /// Bytes of each.
    pub each: u64,
}

impl Part {
    /// `count × each`, saturating.
    pub fn bytes(&self) -> u64 {
        self.count.saturating_mul(self.each)
    }
}

impl fmt::Display for Part {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {} × {} B", grouped(self.count), self.what, self.each)
    }
}

/// A job's plan: its memory at the peak and its output, as parts, with the advice to give
/// when it does not fit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Budget {
    /// The job, as the user would name it: "`analyze`".
    pub job: String,
    /// What is held in memory at once.
    pub memory: Vec<Part>,
    /// What is written to disk.
    pub disk: Vec<Part>,
    /// How to make the job smaller: "lower --cells or --res".
    pub smaller: String,
}

/// A job that does not fit its limits.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{job} needs {} of {}, over the limit of {} ({}): {parts}; {smaller}, or set the limit with {} SIZE{}",
    about(*.estimate), what(*.resource), human(*.limit), origin_text(.origin, *.resource),
    .resource.flag(), suggest(*.estimate, *.resource))]
pub struct BudgetError {
    /// The job refused.
    pub job: String,
    /// The resource it would exceed.
    pub resource: Resource,
    /// The estimate, bytes.
    pub estimate: u64,
    /// The limit, bytes.
    pub limit: u64,
    /// How the limit was set.
    pub origin: Origin,
    /// The parts of the estimate, as text.
    pub parts: String,
    /// How to make the job smaller.
    pub smaller: String,
}

fn what(r: Resource) -> &'static str {
    match r {
        Resource::Memory => "memory",
        Resource::Disk => "disk space",
    }
}

fn origin_text(o: &Origin, r: Resource) -> String {
    match o {
        Origin::Flag => format!("set by {}", r.flag()),
        Origin::Physical(total) => format!(
            "{}% of the {} of physical memory",
            (MEMORY_FRACTION * 100.0).round(),
            human(*total)
        ),
        Origin::Cgroup(bytes, file) => format!(
            "{}% of the {} cgroup limit in `{file}`",
            (MEMORY_FRACTION * 100.0).round(),
            human(*bytes)
        ),
        Origin::ProcessLimit(bytes, name) => format!(
            "{}% of the {} process limit {name}, `ulimit -{}`",
            (MEMORY_FRACTION * 100.0).round(),
            human(*bytes),
            if *name == "RLIMIT_AS" { 'v' } else { 'd' }
        ),
        Origin::Fallback => "physical memory could not be read".to_string(),
        Origin::FreeSpace(dir) => format!("the free space where `{dir}` is"),
    }
}

/// "about 1.0 GiB", or "more than 16.0 EiB" for an estimate that saturated.
fn about(estimate: u64) -> String {
    match estimate {
        u64::MAX => format!("more than {}", human(u64::MAX)),
        e => format!("about {}", human(e)),
    }
}

/// A limit to suggest: the estimate rounded up to whole GiB (or MiB below one GiB); none past
/// a PiB, which no machine holds.
fn suggest(estimate: u64, r: Resource) -> String {
    let mib = estimate.div_ceil(1 << 20).max(1);
    match mib {
        m if m < 1024 => format!(" (e.g. {} {m}M)", r.flag()),
        m if m < 1 << 30 => format!(" (e.g. {} {}G)", r.flag(), m.div_ceil(1024)),
        _ => String::new(),
    }
}

impl Budget {
    /// An empty plan for `job`; `smaller` tells how to shrink it ("lower --cells or --res").
    pub fn new(job: impl Into<String>, smaller: impl Into<String>) -> Budget {
        Budget {
            job: job.into(),
            memory: Vec::new(),
            disk: Vec::new(),
            smaller: smaller.into(),
        }
    }

    /// Adds `count` things of `each` bytes held in memory.
    pub fn memory(mut self, what: impl Into<String>, count: u64, each: u64) -> Budget {
        self.memory.push(Part {
            what: what.into(),
            count,
            each,
        });
        self
    }

    /// Adds `count` things of `each` bytes written to the output.
    pub fn disk(mut self, what: impl Into<String>, count: u64, each: u64) -> Budget {
        self.disk.push(Part {
            what: what.into(),
            count,
            each,
        });
        self
    }

    /// Memory at the peak, bytes (saturating).
    pub fn memory_bytes(&self) -> u64 {
        total(&self.memory)
    }

    /// Output bytes (saturating).
    pub fn disk_bytes(&self) -> u64 {
        total(&self.disk)
    }

    /// Checks the plan against `limits`: memory first, then disk.
    ///
    /// # Errors
    /// [`BudgetError`] naming the estimate, its parts, the limit, how it was set and the flag
    /// that changes it.
    pub fn check(&self, limits: &Limits) -> Result<(), BudgetError> {
        let refuse = |resource, parts: &[Part], limit: &Limit| BudgetError {
            job: self.job.clone(),
            resource,
            estimate: total(parts),
            limit: limit.bytes,
            origin: limit.origin.clone(),
            parts: parts
                .iter()
                .filter(|p| p.bytes() > 0)
                .map(Part::to_string)
                .collect::<Vec<_>>()
                .join(" + "),
            smaller: self.smaller.clone(),
        };
        if self.memory_bytes() > limits.memory.bytes {
            return Err(refuse(Resource::Memory, &self.memory, &limits.memory));
        }
        if let Some(disk) = &limits.disk {
            if self.disk_bytes() > disk.bytes {
                return Err(refuse(Resource::Disk, &self.disk, disk));
            }
        }
        Ok(())
    }
}

fn total(parts: &[Part]) -> u64 {
    parts.iter().fold(0u64, |s, p| s.saturating_add(p.bytes()))
}

/// Product of three counts, saturating.
pub fn product(n: [u64; 3]) -> u64 {
    n.iter().fold(1u64, |p, &x| p.saturating_mul(x))
}

/// Lattice points of a domain: `(shape + 1)` along each axis (a mesh needs the far plane).
pub fn lattice_points(domain: &Domain) -> u64 {
    product(domain.shape().map(|n| n.saturating_add(1)))
}

/// The grid's bound on a mesh of `domain`: at most [`MAX_TRIS_PER_CUBE`] triangles per cube
/// plus [`MAX_CAP_TRIS_PER_SQUARE`] per face square of the domain (caps), and at most three
/// vertices per lattice point (one per edge it owns) plus one per boundary point (cap corners).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MeshBound {
    /// Vertices, at most.
    pub vertices: u64,
    /// Triangles, at most.
    pub triangles: u64,
}

/// The mesh bound of `domain` (see [`MeshBound`]); `caps` for solids and sheets.
pub fn mesh_bound(domain: &Domain, caps: bool) -> MeshBound {
    let [x, y, z] = domain.shape();
    let cubes = product([x, y, z]);
    let squares = 2u64
        .saturating_mul(x.saturating_mul(y))
        .saturating_add(2u64.saturating_mul(y.saturating_mul(z)))
        .saturating_add(2u64.saturating_mul(x.saturating_mul(z)));
    let points = lattice_points(domain);
    let mut triangles = cubes.saturating_mul(MAX_TRIS_PER_CUBE);
    let mut vertices = points.saturating_mul(3);
    if caps {
        triangles = triangles.saturating_add(squares.saturating_mul(MAX_CAP_TRIS_PER_SQUARE));
        vertices = vertices.saturating_add(squares);
    }
    MeshBound { vertices, triangles }
}

/// Triangles per square of a cell's faces that the up-front plans expect of a surface: for a
/// domain of cells of `r₁ × r₂ × r₃` samples, this many times `r₁r₂ + r₂r₃ + r₃r₁` per cell.
/// Measured at `--res` 32 to 128 on the CPU: P 2.5, G 3.2, D 4.0, the P surface modulated by
/// G 2.5, the graded gyroid sheet 6.4 (two walls). Not a bound: what exceeds it is caught by
/// the exact count after sampling.
pub const ESTIMATED_TRIS_PER_SQUARE: u64 = 8;

/// Vertices per square of a cell's faces that the up-front plans expect (about half the
/// triangles of a closed surface; measured 1.3 to 3.3).
pub const ESTIMATED_VERTICES_PER_SQUARE: u64 = 4;

/// The up-front estimate of a mesh of `domain` (`caps` for solids and sheets): the walls at
/// [`ESTIMATED_TRIS_PER_SQUARE`] and [`ESTIMATED_VERTICES_PER_SQUARE`] per square of the
/// cells' faces, at most the grid's bound ([`mesh_bound`]); the caps at the grid's bound (they
/// grow with the domain's faces only). The mesh itself is counted exactly before it is made.
pub fn mesh_estimate(domain: &Domain, caps: bool) -> MeshBound {
    let [x, y, z] = domain.res.map(u64::from);
    let cells = product(domain.cells.map(u64::from));
    let squares = cells.saturating_mul(
        x.saturating_mul(y)
            .saturating_add(y.saturating_mul(z))
            .saturating_add(z.saturating_mul(x)),
    );
    let walls = mesh_bound(domain, false);
    let all = mesh_bound(domain, caps);
    let (cap_vertices, cap_triangles) = (all.vertices - walls.vertices, all.triangles - walls.triangles);
    MeshBound {
        vertices: walls
            .vertices
            .min(squares.saturating_mul(ESTIMATED_VERTICES_PER_SQUARE))
            .saturating_add(cap_vertices),
        triangles: walls
            .triangles
            .min(squares.saturating_mul(ESTIMATED_TRIS_PER_SQUARE))
            .saturating_add(cap_triangles),
    }
}

/// About how many bonds per cell `cutoff` Å gives among `sites` sites in a cell of `volume`
/// Å³: half the sites in a ball of that radius, per site, at the mean density. `render
/// --bonds` refuses by the same estimate ([`crate::render::bonds::estimate_bonds`]). Saturates
/// at `u64::MAX`; 0 for an empty or degenerate cell.
pub fn estimate_bonds(sites: u64, volume: f64, cutoff: f64) -> u64 {
    let b = bonds_per_cell(sites, volume, cutoff);
    if b.is_nan() || volume <= 0.0 {
        0
    } else {
        b as u64 // saturates at u64::MAX for +inf
    }
}

/// [`estimate_bonds`] as a float: half the sites in a ball of radius `cutoff`, per site.
/// Exact for none, but cheap, and close for large cutoffs, where the search itself would take
/// too long.
pub fn bonds_per_cell(sites: u64, volume: f64, cutoff: f64) -> f64 {
    let n = sites as f64;
    let ball = 4.0 / 3.0 * std::f64::consts::PI * cutoff.powi(3);
    n * (ball * n / volume) / 2.0
}

/// The volume of the cell spanned by `cell`'s rows, Å³.
pub fn cell_volume(cell: &[[f64; 3]; 3]) -> f64 {
    let [a, b, c] = cell;
    let x = [
        b[1] * c[2] - b[2] * c[1],
        b[2] * c[0] - b[0] * c[2],
        b[0] * c[1] - b[1] * c[0],
    ];
    (a[0] * x[0] + a[1] * x[1] + a[2] * x[2]).abs()
}

/// Header bytes of any output, at most: the plans add one.
pub const HEADER_BYTES: u64 = 4096;

/// Bytes of working memory per sample of a mesh slab: the f32 value, the inside bit, the
/// mask, the case, two u32 vertex indices and the source's f32 output. Divide a memory budget
/// by this to get [`crate::mesh::MeshOptions::tile_samples`] ([`samples_in_mib`]).
pub const MESH_BYTES_PER_SAMPLE: u64 = 19;

/// Samples of `bytes_per_sample` bytes in `mib` MiB, at least one, saturating: the tile that
/// `--tile-mib` asks for (4 bytes a sample for `eval`, [`MESH_BYTES_PER_SAMPLE`] for `mesh`).
pub fn samples_in_mib(mib: u64, bytes_per_sample: u64) -> u64 {
    (mib.max(1).saturating_mul(1 << 20) / bytes_per_sample.max(1)).max(1)
}

/// Bytes held per sample of an `eval` tile: three f32 tiles in flight (evaluated, queued,
/// written) and the writer's own buffer (text for `.cube`, a transposed copy for `.vti`).
pub const EVAL_BYTES_PER_TILE_SAMPLE: u64 = 3 * 4 + 14;

/// Bytes of one entry of a tile list ([`crate::Tile`]).
pub const TILE_BYTES: u64 = 48;

/// Bytes of one bond in a neighbour list ([`crate::atoms::bonds::Bond`]).
pub const BOND_BYTES: u64 = 40;

/// Bytes held per point of `eval --at` besides its values: the f64 coordinates.
pub const POINT_BYTES: u64 = 24;

/// Points a GPU batch of `eval --at` holds on the host at most (its f32 coordinates and
/// results): [`crate::gpu::points::DEFAULT_BATCH`].
pub const POINT_BATCH: u64 = 1 << 18;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_size("4096"), Ok(4096));
        assert_eq!(parse_size("8G"), Ok(8 << 30));
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("512m"), Ok(512 << 20));
        assert_eq!(parse_size("64KiB"), Ok(64 << 10));
        assert_eq!(parse_size("1.5T"), Ok(3 << 39));
        assert_eq!(parse_size(" 2 GB "), Ok(2 << 30));
        for bad in ["", "G", "-1G", "8X", "1e3", "inf", "99999999999T", "1.2.3M"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn meminfo_gives_bytes() {
        let text = "MemTotal:       24683536 kB\nMemFree:        21058696 kB\n";
        assert_eq!(parse_meminfo(text), Some(24683536 * 1024));
        assert_eq!(parse_meminfo("MemFree: 1 kB\n"), None);
        assert_eq!(parse_meminfo("MemTotal: lots kB\n"), None);
    }

    #[test]
    fn cgroup_limits_are_read_where_the_process_is() {
        assert_eq!(parse_cgroup_limit("2147483648\n"), Some(2 << 30));
        assert_eq!(parse_cgroup_limit("max\n"), None, "cgroup v2: no limit");
        assert_eq!(parse_cgroup_limit("9223372036854771712\n"), None, "cgroup v1: no limit");
        assert_eq!(parse_cgroup_limit(""), None);
        let paths = |cgroup, mountinfo| -> Vec<String> {
            cgroup_limit_files(cgroup, mountinfo)
                .iter()
                .map(|p| p.display().to_string())
                .collect()
        };
        // cgroup v2 (a SLURM step in a systemd slice): the group and its ancestors, own first.
        let v2 = "30 23 0:26 / /sys/fs/cgroup rw,nosuid shared:4 - cgroup2 cgroup2 rw,nsdelegate\n";
        assert_eq!(
            paths("0::/system.slice/slurmstepd.scope/job_7/step_0\n", v2),
            [
                "/sys/fs/cgroup/system.slice/slurmstepd.scope/job_7/step_0/memory.max",
                "/sys/fs/cgroup/system.slice/slurmstepd.scope/job_7/memory.max",
                "/sys/fs/cgroup/system.slice/slurmstepd.scope/memory.max",
                "/sys/fs/cgroup/system.slice/memory.max",
                "/sys/fs/cgroup/memory.max",
            ]
        );
        // A container with its own cgroup namespace sees its group as the root.
        assert_eq!(paths("0::/\n", v2), ["/sys/fs/cgroup/memory.max"]);
        // cgroup v1 beside a unified hierarchy: the memory controller's files, and v2's.
        let hybrid = "33 32 0:30 / /sys/fs/cgroup/cpu rw,relatime - cgroup cgroup rw,cpu\n\
                      36 32 0:33 / /sys/fs/cgroup/memory rw,relatime - cgroup cgroup rw,memory\n\
                      42 32 0:39 / /sys/fs/cgroup/unified rw,relatime - cgroup2 cgroup2 rw\n";
        assert_eq!(
            paths("4:memory:/jobs/j1\n1:cpu:/jobs/j1\n0::/\n", hybrid),
            [
                "/sys/fs/cgroup/memory/jobs/j1/memory.limit_in_bytes",
                "/sys/fs/cgroup/memory/jobs/memory.limit_in_bytes",
                "/sys/fs/cgroup/memory/memory.limit_in_bytes",
                "/sys/fs/cgroup/unified/memory.max",
            ]
        );
        // A container whose mount's root is its own group (Docker without a namespace).
        let docker = "612 601 0:33 /docker/ab12 /sys/fs/cgroup/memory ro - cgroup cgroup rw,memory\n";
        assert_eq!(
            paths("9:memory:/docker/ab12\n", docker),
            ["/sys/fs/cgroup/memory/memory.limit_in_bytes"]
        );
        assert_eq!(
            paths("9:memory:/elsewhere\n", docker),
            ["/sys/fs/cgroup/memory/memory.limit_in_bytes"],
            "a group outside the mount is read at the mount point"
        );
        // Without mountinfo: the usual mount points.
        assert_eq!(
            paths("0::/a\n", ""),
            ["/sys/fs/cgroup/a/memory.max", "/sys/fs/cgroup/memory.max"]
        );
        assert_eq!(paths("", v2), Vec::<String>::new());
    }

    #[test]
    fn process_limits_are_read_from_their_soft_values() {
        let text = "Limit                     Soft Limit           Hard Limit           Units     \n\
                    Max cpu time              unlimited            unlimited            seconds   \n\
                    Max data size             unlimited            unlimited            bytes     \n\
                    Max address space         4294967296           unlimited            bytes     \n";
        assert_eq!(parse_limits(text), [(4 << 30, "RLIMIT_AS")]);
        let both = text.replace(
            "Max data size             unlimited",
            "Max data size             1073741824",
        );
        assert_eq!(parse_limits(&both), [(4 << 30, "RLIMIT_AS"), (1 << 30, "RLIMIT_DATA")]);
        assert_eq!(parse_limits(""), []);
    }

    #[test]
    fn refusals_say_which_limit_set_the_default() {
        let refuse = |origin| {
            let l = Limits {
                memory: Limit { bytes: 1, origin },
                disk: None,
            };
            Budget::new("`x`", "lower --res")
                .memory("samples", 2, 1)
                .check(&l)
                .unwrap_err()
                .to_string()
        };
        let m = refuse(Origin::Cgroup(2 << 30, "/sys/fs/cgroup/memory.max".into()));
        assert!(
            m.contains("(75% of the 2.0 GiB cgroup limit in `/sys/fs/cgroup/memory.max`)"),
            "{m}"
        );
        let m = refuse(Origin::ProcessLimit(1 << 30, "RLIMIT_AS"));
        assert!(
            m.contains("(75% of the 1.0 GiB process limit RLIMIT_AS, `ulimit -v`)"),
            "{m}"
        );
        let m = refuse(Origin::Physical(16 << 30));
        assert!(m.contains("(75% of the 16.0 GiB of physical memory)"), "{m}");
    }

    #[test]
    fn human_sizes() {
        assert_eq!(human(512), "512 B");
        assert_eq!(human(1536), "1.5 KiB");
        assert_eq!(human(1 << 40), "1.0 TiB");
        assert_eq!(human(u64::MAX), "16.0 EiB");
        assert_eq!(grouped(1049067596804), "1,049,067,596,804");
        assert_eq!(grouped(12), "12");
    }

    fn limits(memory: u64, disk: Option<u64>) -> Limits {
        Limits {
            memory: Limit {
                bytes: memory,
                origin: Origin::Flag,
            },
            disk: disk.map(|bytes| Limit {
                bytes,
                origin: Origin::FreeSpace("out".into()),
            }),
        }
    }

    #[test]
    fn plans_sum_their_parts_and_refuse_with_the_flag() {
        let b = Budget::new("`eval`", "lower --res")
            .memory("samples", 1000, 4)
            .memory("tiles", 3, 8)
            .disk("samples", 1000, 4);
        assert_eq!(b.memory_bytes(), 4024);
        assert_eq!(b.disk_bytes(), 4000);
        assert!(b.check(&limits(4024, Some(4000))).is_ok());
        let e = b.check(&limits(4023, None)).unwrap_err();
        assert_eq!((e.resource, e.estimate, e.limit), (Resource::Memory, 4024, 4023));
        let msg = e.to_string();
        for needle in [
            "`eval` needs about 3.9 KiB of memory",
            "limit of 3.9 KiB",
            "1,000 samples × 4 B",
        ] {
            assert!(msg.contains(needle), "{needle}: {msg}");
        }
        assert!(msg.contains("lower --res, or set the limit with --max-memory SIZE (e.g. --max-memory 1M)"));
        let e = b.check(&limits(1 << 20, Some(100))).unwrap_err();
        assert_eq!(e.resource, Resource::Disk);
        assert!(e.to_string().contains("--max-disk") && e.to_string().contains("free space where `out`"));
        // Without a known disk limit only memory is checked.
        assert!(b.check(&limits(1 << 20, None)).is_ok());
    }

    #[test]
    fn user_numbers_saturate_instead_of_overflowing() {
        let b = Budget::new("x", "y")
            .memory("atoms", u64::MAX, 48)
            .memory("more", u64::MAX, u64::MAX);
        assert_eq!(b.memory_bytes(), u64::MAX);
        assert!(b.check(&Limits::unlimited()).is_ok());
        let e = b.check(&limits(1 << 30, None)).unwrap_err().to_string();
        assert!(
            e.contains("needs more than 16.0 EiB") && e.ends_with("--max-memory SIZE"),
            "{e}"
        );
        assert_eq!(product([u64::MAX, 2, 3]), u64::MAX);
        assert_eq!(product([u64::MAX, 2, 0]), 0, "nothing times anything");
        assert_eq!(product([3, 4, 5]), 60);
        assert_eq!(estimate_bonds(u64::MAX, 1.0, 1e300), u64::MAX);
        assert_eq!(estimate_bonds(10, 0.0, 1.0), 0);
    }

    #[test]
    fn analyze_plans_the_sorted_copy_of_a_volume_fraction() {
        let d = Domain::cube(1, 16).unwrap();
        let plain = analyze(&d, false).memory_bytes();
        assert_eq!(analyze(&d, true).memory_bytes(), plain + 17 * 17 * 17 * 4);
    }

    #[test]
    fn mesh_bounds_come_from_the_grid() {
        let d = Domain::new([1; 3], [4, 5, 6]).unwrap();
        let m = mesh_bound(&d, false);
        assert_eq!(m.triangles, 5 * 4 * 5 * 6);
        assert_eq!(m.vertices, 3 * 5 * 6 * 7);
        let c = mesh_bound(&d, true);
        assert_eq!(c.triangles, m.triangles + 3 * 2 * (20 + 30 + 24));
        assert_eq!(crate::mesh::tables::MAX_TRIS as u64, MAX_TRIS_PER_CUBE);
        assert_eq!(crate::mesh::tables::MAX_CAP_TRIS as u64, MAX_CAP_TRIS_PER_SQUARE);
        assert_eq!(lattice_points(&d), 5 * 6 * 7);
    }

    #[test]
    fn mesh_estimates_follow_the_cells_faces_below_the_grid_bound() {
        let d = Domain::new([2, 1, 1], [64, 64, 32]).unwrap();
        let e = mesh_estimate(&d, false);
        let squares = 2 * (64 * 64 + 64 * 32 + 32 * 64);
        assert_eq!(e.triangles, ESTIMATED_TRIS_PER_SQUARE * squares);
        assert_eq!(e.vertices, ESTIMATED_VERTICES_PER_SQUARE * squares);
        // Caps are planned at the grid's bound.
        let (c, walls, all) = (mesh_estimate(&d, true), mesh_bound(&d, false), mesh_bound(&d, true));
        assert_eq!(c.triangles - e.triangles, all.triangles - walls.triangles);
        assert_eq!(c.vertices - e.vertices, all.vertices - walls.vertices);
        // A coarse grid is planned at most at its bound.
        let coarse = Domain::cube(2, 4).unwrap();
        let (e, b) = (mesh_estimate(&coarse, true), mesh_bound(&coarse, true));
        assert_eq!(e.triangles, b.triangles);
        assert!(e.vertices <= b.vertices);
        let huge = Domain {
            cells: [u32::MAX; 3],
            res: [u32::MAX; 3],
        };
        assert_eq!(mesh_estimate(&huge, true).triangles, u64::MAX);
    }

    #[test]
    fn the_estimate_holds_the_presets_meshes() {
        use crate::mesh::{MeshKind, MeshOptions, Mesher, Side};
        for name in ["P", "G", "D"] {
            let model = crate::Model::preset(name).unwrap();
            for res in [16, 32, 48] {
                let d = Domain::cube(1, res).unwrap();
                for (kind, caps) in [(MeshKind::Surface, false), (MeshKind::Solid(Side::Below), true)] {
                    let m = Mesher::new(&model, d, MeshOptions::new(kind)).unwrap().mesh().unwrap();
                    let e = mesh_estimate(&d, caps);
                    assert!(m.triangles.len() as u64 <= e.triangles, "{name} {res} {kind:?}");
                    assert!(m.positions.len() as u64 <= e.vertices, "{name} {res} {kind:?}");
                }
            }
        }
    }

    #[test]
    fn counted_plans_use_the_counts() {
        let d = Domain::cube(1, 192).unwrap();
        let m = crate::mesh::MeshCount {
            vertices: 1000,
            triangles: 2000,
        };
        let b = analyze_counted(&d, false, m);
        assert_eq!(
            b.memory_bytes(),
            193u64.pow(3) * 15 + 1000 * ANALYZE_VERTEX_BYTES + 2000 * ANALYZE_TRIANGLE_BYTES
        );
        // The plan up front is far below the grid's bound of old (3.4 GB at --res 192).
        assert!(
            analyze(&d, false).memory_bytes() < 400 << 20,
            "{}",
            human(analyze(&d, false).memory_bytes())
        );
        let counts = crate::mesh::MeshCounts {
            slab: m,
            largest: m,
            total: m,
        };
        let slab = mesh(&d, 1 << 20, false).memory[0].clone();
        let c = mesh_counted(&d, 1 << 20, &counts);
        assert_eq!(c.memory[0], slab, "the samples are planned as before");
        assert_eq!(
            c.memory_bytes(),
            slab.bytes() + 3 * 1000 * VERTEX_BYTES + 3 * 2000 * TRIANGLE_BYTES
        );
        let job = RenderJob {
            size: (10, 10),
            surface: Some(d),
            surface_repeats: [1; 3],
            lattice: None,
            search: None,
            format: crate::render::ImageFormat::Png,
            lines_file: 0,
        };
        let r = render_counted(&job, &counts);
        let base = render(&RenderJob { surface: None, ..job }).memory_bytes();
        assert_eq!(
            r.memory_bytes(),
            base + 5 * 1000 * 24 + 6 * 2000 * 12 + RENDER_CELL_BYTES
        );
    }

    #[test]
    fn eval_plans_list_at_least_the_tiles_planned() {
        for (cells, res, tile) in [
            ([1, 1, 1], [7, 5, 3], 7),
            ([2, 3, 1], [5, 4, 9], 30),
            ([1; 3], [10; 3], 101),
            ([1; 3], [3, 3, 19], 10),
            ([1; 3], [9, 19, 1], 37),
        ] {
            let d = Domain::new(cells, res).unwrap();
            let planned = crate::TilePlan::new(d, tile, 0).tiles.len() as u64;
            let b = eval(&d, tile, crate::field::FieldFormat::Npy);
            assert!(
                b.memory[1].count >= planned,
                "{cells:?} {res:?} {tile}: {planned} tiles"
            );
            assert_eq!(b.disk_bytes(), d.len() * 4 + HEADER_BYTES);
        }
    }

    #[test]
    fn tiles_from_mib_saturate() {
        assert_eq!(samples_in_mib(64, 4), 16 << 20);
        assert_eq!(samples_in_mib(0, 4), 1 << 18, "at least one MiB");
        assert_eq!(samples_in_mib(u64::MAX, 19), u64::MAX / 19);
        assert_eq!(samples_in_mib(1, u64::MAX), 1);
        let d = Domain::cube(1, 8).unwrap();
        assert_eq!(eval(&d, u64::MAX, crate::field::FieldFormat::Npy).memory[0].count, 512);
    }

    #[test]
    fn render_plans_grow_with_what_is_drawn() {
        let job = RenderJob {
            size: (1920, 1080),
            surface: Some(Domain::cube(1, 48).unwrap()),
            surface_repeats: [1; 3],
            lattice: Some([80; 3]),
            search: None,
            format: crate::render::ImageFormat::Png,
            lines_file: 0,
        };
        let base = render(&job).memory_bytes();
        assert!(base < 1 << 30, "the default scene plans {}", human(base));
        let huge = |j: RenderJob| render(&j).memory_bytes();
        let search = SearchCost {
            samples: 256 * 256 * 256,
            bytes_per_sample: INTERSECT_BYTES_PER_SAMPLE,
            period: [8; 3],
            res: 32,
        };
        assert_eq!(
            huge(RenderJob {
                search: Some(search),
                ..job
            }),
            base + search.bytes(),
            "the lattice's search is planned"
        );
        assert!(
            huge(RenderJob {
                lattice: Some([100_000; 3]),
                ..job
            }) > 400 << 30
        );
        assert!(
            huge(RenderJob {
                lattice: Some([100_000, 1, 1]),
                ..job
            }) > 400 << 30
        );
        assert_eq!(
            huge(RenderJob {
                surface_repeats: [100_000; 3],
                ..job
            }),
            u64::MAX.min(base + 24_000_000_000_000_000 - 24)
        );
        assert_eq!(
            huge(RenderJob {
                lines_file: 1 << 30,
                ..job
            }),
            base + (1 << 30) * RENDER_BYTES_PER_LINE_FILE_BYTE,
            "the polylines are planned by their file"
        );
        assert_eq!(
            render(&RenderJob {
                surface: None,
                lattice: None,
                ..job
            })
            .disk_bytes(),
            1080 * (1920 * 4 + 1) + 127 * 5 + 12 + HEADER_BYTES
        );
    }

    #[test]
    fn image_files_are_never_larger_than_planned() {
        use crate::render::{Image, ImageFormat};
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut noise = |n: usize| -> Vec<u8> {
            (0..n)
                .map(|_| {
                    seed ^= seed << 13;
                    seed ^= seed >> 7;
                    seed ^= seed << 17;
                    (seed >> 24) as u8
                })
                .collect()
        };
        // Noise does not compress; a tall, narrow image has the most rows (a filter byte each)
        // per pixel: 4 B a pixel and a header were not enough for it.
        for (w, h) in [(1, 1), (2, 9000), (67, 33), (300, 200), (9, 9)] {
            for opaque in [false, true] {
                let mut rgba = noise(w * h * 4);
                if opaque {
                    rgba.iter_mut().skip(3).step_by(4).for_each(|a| *a = 255);
                }
                let image = Image {
                    width: w as u32,
                    height: h as u32,
                    rgba,
                    opaque,
                };
                let mut formats = vec![ImageFormat::Png];
                if opaque {
                    formats.push(ImageFormat::Jpeg);
                }
                for format in formats {
                    let mut file = Vec::new();
                    match format {
                        ImageFormat::Png => image.write_png(&mut file).unwrap(),
                        ImageFormat::Jpeg => image.write_jpeg(&mut file).unwrap(),
                    }
                    let planned = render(&RenderJob {
                        size: (w as u32, h as u32),
                        surface: None,
                        surface_repeats: [1; 3],
                        lattice: None,
                        search: None,
                        format,
                        lines_file: 0,
                    })
                    .disk_bytes();
                    assert!(
                        file.len() as u64 <= planned,
                        "{format:?} {w}×{h} (opaque {opaque}): {} bytes written, {planned} planned",
                        file.len()
                    );
                }
            }
        }
    }

    #[test]
    fn atom_plans_count_the_supercell_before_and_after_the_search() {
        use crate::atoms::AtomFormat;
        let search = SearchCost {
            samples: 32 * 32 * 32,
            bytes_per_sample: FOCI_BYTES_PER_SAMPLE,
            period: [1; 3],
            res: 32,
        };
        let before = atom_search(&search, [100_000; 3], AtomFormat::Extxyz);
        assert_eq!(before.disk_bytes(), 28 * 1_000_000_000_000_000);
        assert!(before.memory_bytes() > 200 << 30);
        let mut c = crate::atoms::Crystal::orthorhombic([2.87; 3]);
        c.push("Fe", [0.0; 3]);
        c.push("Fe", [0.5; 3]);
        let after = atoms(&c, None, false, [10; 3], AtomFormat::Pdb);
        assert_eq!(after.disk_bytes(), 2000 * 81 + HEADER_BYTES);
        let bonded = atoms(&c, Some(2.6), true, [10; 3], AtomFormat::Pdb);
        assert!(bonded.disk_bytes() > after.disk_bytes(), "bridging atoms are counted");
        assert_eq!(
            atoms(&c, Some(1e9), false, [1; 3], AtomFormat::Pdb).memory_bytes(),
            u64::MAX
        );
    }

    #[test]
    fn searches_cost_what_their_method_costs_over_the_period_they_search() {
        let load = |text: &str| crate::Model::from_toml(text, "example").unwrap();
        let cost = |text: &str, res| search_cost(&load(text), res).unwrap();
        let c = cost(include_str!("../examples/fig14_bcc_from_p.toml"), 32);
        assert_eq!(
            (c.samples, c.bytes_per_sample, c.period),
            (32 * 32 * 32, FOCI_BYTES_PER_SAMPLE, [1; 3])
        );
        // Sodalite's functions repeat over 2×2×2 cells: the search grid is 64³ at --res 32.
        let c = cost(include_str!("../examples/fig12_sodalite.toml"), 32);
        assert_eq!(
            (c.samples, c.bytes_per_sample, c.period),
            (64 * 64 * 64, INTERSECT_BYTES_PER_SAMPLE, [2; 3])
        );
        // Modulation closes its grid with one sample more along each axis.
        let c = cost(include_str!("../examples/fig13_modulation_loci.toml"), 32);
        assert_eq!(
            (c.samples, c.bytes_per_sample),
            (33 * 33 * 33, MODULATION_BYTES_PER_SAMPLE)
        );
        // Terms of wavelength 4 cells: 256³ samples at --res 64, 64 times sodalite's grid.
        let l4 = "[surfaces]\nA = { preset = \"P\" }\n\
                  U = { A = [1, 1], H = [[1, -1, -1], [1, 1, 1]], P = [0, 0], L = [4, 4] }\n\
                  V = { A = [1], H = [[2, 0, 0]], P = [0], L = [4] }\n\
                  [model]\nphi = \"intersection(A, U, V)\"\n\
                  [atoms]\nmethod = \"intersect\"\nsurfaces = [\"A\", \"U\", \"V\"]\nlevels = [0, 0, 0]\nspecies = \"Si\"\n";
        let c = cost(l4, 64);
        assert_eq!((c.samples, c.period), (256 * 256 * 256, [4; 3]));
        let plan = atom_search(&c, [1; 3], crate::atoms::AtomFormat::Extxyz);
        assert!(
            plan.memory_bytes() > 30 << 20,
            "the grid that peaked at 138 MB plans {}",
            human(plan.memory_bytes())
        );
        assert!(plan.check(&limits(30 << 20, None)).unwrap_err().to_string().contains(
            "16,777,216 search samples (the functions' common period of 4×4×4 cells, 64 a cell edge) × 12 B"
        ));
        let modulated = l4.replace("method = \"intersect\"", "method = \"modulation\"");
        assert_eq!(cost(&modulated, 64).samples, 257 * 257 * 257);
        // Sets are searched one after another: the costliest one plans.
        let sets = "[surfaces]\nA = { preset = \"P\" }\nCX = { A = [1], H = [[1, 0, 0]] }\n\
                    CY = { A = [1], H = [[0, 1, 0]] }\n\
                    U = { A = [1, 1], H = [[1, -1, -1], [1, 1, 1]], P = [0, 0], L = [4, 4] }\n\
                    V = { A = [1], H = [[2, 0, 0]], P = [0], L = [4] }\n[model]\nphi = \"A\"\n\
                    [[atoms]]\nmethod = \"intersect\"\nsurfaces = [\"A\", \"CX\", \"CY\"]\nspecies = \"K\"\n\
                    [[atoms]]\nmethod = \"intersect\"\nsurfaces = [\"A\", \"U\", \"V\"]\nspecies = \"Si\"\n";
        assert_eq!(cost(sets, 16).samples, 64 * 64 * 64);
        let no_atoms = cost("[surfaces]\nP = { preset = \"P\" }\n[model]\nphi = \"P\"\n", 8);
        assert_eq!(
            (no_atoms.samples, no_atoms.bytes_per_sample),
            (512, FOCI_BYTES_PER_SAMPLE)
        );
    }

    #[test]
    fn record_sizes_are_the_types() {
        assert_eq!(std::mem::size_of::<crate::atoms::bonds::Bond>() as u64, BOND_BYTES);
        assert_eq!(std::mem::size_of::<crate::atoms::Site>() as u64, SITE_BYTES);
        assert_eq!(std::mem::size_of::<crate::Tile>() as u64, TILE_BYTES);
    }

    #[test]
    fn the_bond_estimate_is_within_twice_the_real_count() {
        // Sites spread evenly (BCC, FCC, simple cubic, sodalite's framework), cutoffs from just
        // past the nearest neighbours to five times them: the estimate is the real count of
        // bonds within a factor of 2 (clustered sites can pass it; the list stops at the limit).
        use crate::atoms::{bonds::neighbours, Crystal};
        let lattice = |a: f64, sites: &[[f64; 3]]| {
            let mut c = Crystal::orthorhombic([a; 3]);
            for &f in sites {
                c.push("X", f);
            }
            c
        };
        let sodalite = {
            let model = crate::Model::from_toml(include_str!("../examples/fig12_sodalite.toml"), "sodalite").unwrap();
            crate::atoms::build::crystal(&model, 16).unwrap().0
        };
        let crystals = [
            ("BCC", lattice(2.87, &[[0.0; 3], [0.5; 3]])),
            (
                "FCC",
                lattice(3.61, &[[0.0; 3], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]]),
            ),
            ("simple cubic", lattice(3.35, &[[0.0; 3]])),
            ("sodalite", sodalite),
        ];
        for (name, c) in &crystals {
            let nearest = neighbours(c, 20.0)
                .iter()
                .map(|b| b.length)
                .fold(f64::INFINITY, f64::min);
            for factor in [1.1, 1.6, 2.3, 3.2, 5.0] {
                let cutoff = nearest * factor;
                let real = neighbours(c, cutoff).len() as f64;
                let estimate = estimate_bonds(c.sites.len() as u64, cell_volume(&c.cell), cutoff) as f64;
                assert!(
                    estimate <= 2.0 * real && real <= 2.0 * estimate,
                    "{name} at {factor}× the nearest neighbours: {estimate} estimated, {real} real"
                );
            }
        }
        assert_eq!(estimate_bonds(2, 0.0, 1.0), 0, "a degenerate cell");
    }

    #[test]
    fn limits_default_to_physical_memory_and_free_space() {
        let l = Limits::new(None, None, &[Path::new("x.npy")]);
        match l.memory.origin {
            Origin::Physical(total) => assert_eq!(l.memory.bytes, (total as f64 * MEMORY_FRACTION) as u64),
            Origin::Cgroup(bytes, _) | Origin::ProcessLimit(bytes, _) => {
                assert_eq!(l.memory.bytes, (bytes as f64 * MEMORY_FRACTION) as u64)
            }
            Origin::Fallback => assert_eq!(l.memory.bytes, FALLBACK_MEMORY),
            ref o => panic!("{o:?}"),
        }
        #[cfg(unix)]
        assert!(matches!(l.disk, Some(Limit { origin: Origin::FreeSpace(ref d), .. }) if d == "."));
        let l = Limits::new(Some(5), Some(7), &[Path::new("x.npy")]);
        assert_eq!((l.memory.bytes, l.disk.map(|d| d.bytes)), (5, Some(7)));
        assert_eq!(Limits::new(None, None, &[Path::new("/no/such/dir/x.npy")]).disk, None);
        #[cfg(unix)]
        assert_eq!(Limits::new(None, None, &[Path::new("/dev/null")]).disk, None);
        assert_eq!(output_dir(Path::new("a/b.npy")), Path::new("a"));
        assert_eq!(output_dir(Path::new("b.npy")), Path::new("."));
    }
}
