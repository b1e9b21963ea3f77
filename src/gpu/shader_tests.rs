//! Every WGSL module the engine assembles, parsed and validated by naga in every variant the
//! code can produce, and every struct it shares with Rust laid out by naga's layouter against
//! the `#[repr(C)]` struct: size, and each member's name, offset and size. No device needed.
//! The renderer's modules are checked the same way, with these helpers, in
//! `render/shader_tests.rs`.
//!
//! Each module's uniform and storage bindings are walked, so a struct bound without a check
//! here fails the test. The generated φ of every preset and operation is validated by
//! `codegen`'s own tests; here the evaluation kernel is checked in both kernel forms.

use std::collections::BTreeSet;
use std::mem::{offset_of, size_of};

use naga::proc::Layouter;
use naga::valid::{Capabilities, ValidationFlags, Validator};

/// The size of a field's type, through a projection (`field_size(|s: &T| &s.f)`).
pub(crate) fn field_size<T, F>(_: fn(&T) -> &F) -> usize {
    size_of::<F>()
}

/// `(offset, size)` of `$t.$f`.
macro_rules! at {
    ($t:ty, $f:ident) => {
        (
            ::std::mem::offset_of!($t, $f),
            $crate::gpu::shader_tests::field_size(|s: &$t| &s.$f),
        )
    };
}
pub(crate) use at;

/// A parsed, validated and laid-out module, and the structs checked against Rust so far.
pub(crate) struct Checked {
    what: String,
    module: naga::Module,
    layouter: Layouter,
    structs: BTreeSet<String>,
}

impl Checked {
    /// Parses and validates `source` with `caps`, and lays out its types.
    pub(crate) fn new(what: &str, source: &str, caps: Capabilities) -> Checked {
        let module =
            naga::front::wgsl::parse_str(source).unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(source)));
        Validator::new(ValidationFlags::all(), caps)
            .validate(&module)
            .unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(source)));
        let mut layouter = Layouter::default();
        layouter
            .update(module.to_ctx())
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        Checked {
            what: what.to_string(),
            module,
            layouter,
            structs: BTreeSet::new(),
        }
    }

    /// Validates with the default capabilities.
    pub(crate) fn default(what: &str, source: &str) -> Checked {
        Checked::new(what, source, Capabilities::default())
    }

    /// Holds WGSL `struct name` to `size` bytes and exactly `members` (name, offset, size), in
    /// order, as naga's layouter places them.
    pub(crate) fn check(&mut self, name: &str, size: usize, members: &[(&str, (usize, usize))]) -> &mut Self {
        let what = &self.what;
        let (handle, ty) = self
            .module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("{what}: no struct {name}"));
        let naga::TypeInner::Struct { members: got, span } = &ty.inner else {
            panic!("{what}: {name} is not a struct")
        };
        assert_eq!(self.layouter[handle].size as usize, size, "{what}: size of {name}");
        assert_eq!(*span as usize, size, "{what}: span of {name}");
        let names: Vec<_> = got.iter().map(|m| m.name.clone().unwrap_or_default()).collect();
        let want: Vec<_> = members.iter().map(|m| m.0.to_string()).collect();
        assert_eq!(names, want, "{what}: members of {name}");
        for (m, (member, (offset, bytes))) in got.iter().zip(members) {
            assert_eq!(m.offset as usize, *offset, "{what}: offset of {name}.{member}");
            assert_eq!(
                self.layouter[m.ty].size as usize, *bytes,
                "{what}: size of {name}.{member}"
            );
        }
        self.structs.insert(name.to_string());
        self
    }

    /// Every struct bound as a uniform or storage buffer (or as the element of a bound array)
    /// has been checked, besides `apart` (checked by hand).
    pub(crate) fn all_bound_checked(&self, apart: &[&str]) {
        for (_, var) in self.module.global_variables.iter() {
            if !matches!(
                var.space,
                naga::AddressSpace::Uniform | naga::AddressSpace::Storage { .. }
            ) {
                continue;
            }
            let mut ty = &self.module.types[var.ty];
            if let naga::TypeInner::Array { base, .. } = ty.inner {
                ty = &self.module.types[base];
            }
            if let (naga::TypeInner::Struct { .. }, Some(name)) = (&ty.inner, &ty.name) {
                assert!(
                    self.structs.contains(name) || apart.contains(&name.as_str()),
                    "{}: struct {name} (bound as {:?}) has no layout check",
                    self.what,
                    var.name
                );
            }
        }
    }

    /// The layout of struct `name`'s members: (name, offset, size of its type).
    pub(crate) fn members(&self, name: &str) -> Vec<(String, usize, usize)> {
        let (_, ty) = self
            .module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("{}: no struct {name}", self.what));
        let naga::TypeInner::Struct { members, .. } = &ty.inner else {
            panic!("{name} is not a struct")
        };
        members
            .iter()
            .map(|m| {
                (
                    m.name.clone().unwrap_or_default(),
                    m.offset as usize,
                    self.layouter[m.ty].size as usize,
                )
            })
            .collect()
    }
}

#[test]
fn the_evaluation_kernel_validates_and_matches_dispatch_in_both_forms() {
    use super::layout::Dispatch as D;
    let u32s = |o: usize| (o, 4);
    for cfg in super::codegen::tests::cfgs() {
        let surfaces: Vec<_> = ["G", "P"]
            .iter()
            .map(|n| crate::model::presets::find(n).unwrap().0.surface(1))
            .collect();
        let expr = crate::model::Expr::binary(
            crate::model::expr::Binary::Add,
            crate::model::Expr::Surface(0),
            crate::model::Expr::binary(
                crate::model::expr::Binary::Mul,
                crate::model::Expr::Coord(2),
                crate::model::Expr::Surface(1),
            ),
        );
        let src = super::codegen::generate(&expr, &surfaces, &cfg)
            .expect("generates")
            .source;
        let mut m = Checked::default(&format!("eval kernel, workgroup {}", cfg.workgroup), &src);
        m.check(
            "Dispatch",
            size_of::<D>(),
            &[
                ("row0", at!(D, row0)),
                ("row_end", at!(D, row_end)),
                ("rows_per_wg", at!(D, rows_per_wg)),
                ("k_blocks", at!(D, k_blocks)),
                ("wg_x", at!(D, wg_x)),
                ("pitch4", at!(D, pitch4)),
                ("ny", at!(D, ny)),
                ("ez_stride", at!(D, ez_stride)),
                ("start_x", u32s(offset_of!(D, start))),
                ("start_y", u32s(offset_of!(D, start) + 4)),
                ("start_z", u32s(offset_of!(D, start) + 8)),
                ("_pad0", at!(D, _pad0)),
                ("res_x", u32s(offset_of!(D, res))),
                ("res_y", u32s(offset_of!(D, res) + 4)),
                ("res_z", u32s(offset_of!(D, res) + 8)),
                ("_pad1", at!(D, _pad1)),
            ],
        )
        .all_bound_checked(&[]);
        assert!(size_of::<D>() as u64 <= super::plan::DISPATCH_STRIDE);
    }
}

#[test]
fn the_foci_kernels_validate_and_match_their_structs() {
    use super::foci::{RawCandidate as C, SearchParams as S, COUNT_BYTES};
    for cfg in super::codegen::tests::cfgs() {
        let wg = cfg.workgroup;
        let search = |m: &mut Checked| {
            m.check(
                "SearchParams",
                size_of::<S>(),
                &[
                    ("n", at!(S, n)),
                    ("pitch", at!(S, pitch)),
                    ("capacity", at!(S, capacity)),
                    ("_pad", at!(S, _pad)),
                ],
            );
        };
        let mut m = Checked::default("foci laplacian", &super::foci::laplacian_source(wg));
        search(&mut m);
        m.all_bound_checked(&[]);

        let mut m = Checked::default("foci extrema", &super::foci::extrema_source(wg));
        search(&mut m);
        m.check(
            "Candidate",
            size_of::<C>(),
            &[
                ("index", at!(C, index)),
                ("kind", at!(C, kind)),
                ("stencil", at!(C, stencil)),
            ],
        );
        // `Found` is two atomic counters, then the candidates.
        let found = m.members("Found");
        let names: Vec<_> = found.iter().map(|f| f.0.as_str()).collect();
        assert_eq!(names, ["count", "non_finite", "items"]);
        assert_eq!((found[0].1, found[1].1), (0, 4), "the counters");
        assert_eq!(found[2].1 as u64, COUNT_BYTES, "candidates follow the counters");
        assert_eq!(found[2].2, size_of::<C>(), "the stride of the candidates");
        m.all_bound_checked(&["Found"]);
    }
}

#[test]
fn the_supercell_kernel_validates_and_matches_its_structs() {
    use super::supercell::{kernel_source, room, BasisSite as B, CellParams as P, KindRange as K, RawAtom as A};
    assert_eq!((room(0), room(5)), (4, 8));
    for cfg in super::codegen::tests::cfgs() {
        for (kinds, sites) in [(4, 4), (4, 8), (8, 64), (64, 256)] {
            let src = kernel_source(cfg.workgroup, kinds, sites);
            let mut m = Checked::default(&format!("supercell, {kinds} kinds, {sites} sites"), &src);
            m.check(
                "CellParams",
                size_of::<P>(),
                &[
                    ("a", at!(P, a)),
                    ("b", at!(P, b)),
                    ("c", at!(P, c)),
                    ("reps", at!(P, reps)),
                    ("first", at!(P, first)),
                    ("count", at!(P, count)),
                    ("_pad0", (offset_of!(P, _pad), 4)),
                    ("_pad1", (offset_of!(P, _pad) + 4, 4)),
                ],
            )
            .check(
                "KindRange",
                size_of::<K>(),
                &[
                    ("start", at!(K, start)),
                    ("sites", at!(K, sites)),
                    ("first_site", at!(K, first_site)),
                    ("_pad", at!(K, _pad)),
                ],
            )
            .check(
                "BasisSite",
                size_of::<B>(),
                &[("cart", at!(B, cart)), ("frac", at!(B, frac))],
            )
            .check(
                "RawAtom",
                size_of::<A>(),
                &[("pos", at!(A, pos)), ("frac", at!(A, frac))],
            )
            .all_bound_checked(&[]);
        }
    }
}

#[test]
fn the_marching_cubes_kernels_validate_and_match_mc() {
    use super::mc::Mc;
    let mut m = Checked::default("marching cubes", &super::mc::shader_source());
    m.check(
        "Mc",
        size_of::<Mc>(),
        &[
            ("planes", at!(Mc, planes)),
            ("ny1", at!(Mc, ny1)),
            ("nz1", at!(Mc, nz1)),
            ("wg_x", at!(Mc, wg_x)),
            ("sy", at!(Mc, sy)),
            ("pitch4", at!(Mc, pitch4)),
            ("wrap", at!(Mc, wrap)),
            ("caps", at!(Mc, caps)),
            ("x0", at!(Mc, x0)),
            ("shape0", at!(Mc, shape0)),
            ("n_v", at!(Mc, n_v)),
            ("items", at!(Mc, items)),
            ("words", at!(Mc, words)),
            ("volume", at!(Mc, volume)),
            ("_pad1", at!(Mc, _pad1)),
            ("_pad2", at!(Mc, _pad2)),
            ("res", at!(Mc, res)),
            ("level", at!(Mc, level)),
            ("cell", at!(Mc, cell)),
            ("sign", at!(Mc, sign)),
        ],
    )
    .all_bound_checked(&[]);
    // The uniform array of tables is as long as the words the host uploads.
    let tables = m
        .module
        .global_variables
        .iter()
        .find(|(_, v)| v.name.as_deref() == Some("tables"))
        .expect("the tables binding")
        .1;
    assert_eq!(m.layouter[tables.ty].size as usize, super::mc::table_words().len() * 4);
}

#[test]
fn the_hardware_marching_cubes_and_device_normals_kernels_validate_and_match_their_structs() {
    use super::mc::device::{normals_source, Nrm};
    use super::mc::hardware::{shader_source, Hw};
    use super::mc::Mc;
    let mut m = Checked::default("hardware marching cubes", &shader_source());
    let mc: Vec<(String, usize, usize)> = Checked::default("marching cubes", &super::mc::shader_source()).members("Mc");
    assert_eq!(m.members("Mc"), mc, "both forms share struct Mc");
    m.structs.insert("Mc".into());
    assert_eq!(
        m.layouter[m
            .module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some("Mc"))
            .unwrap()
            .0]
            .size as usize,
        size_of::<Mc>()
    );
    m.check(
        "Hw",
        size_of::<Hw>(),
        &[
            ("mode", at!(Hw, mode)),
            ("vertex_cap", at!(Hw, vertex_cap)),
            ("tri_cap", at!(Hw, tri_cap)),
            ("max_dim", at!(Hw, max_dim)),
            ("plane", at!(Hw, plane)),
            ("points", at!(Hw, points)),
            ("_pad0", at!(Hw, _pad0)),
            ("_pad1", at!(Hw, _pad1)),
        ],
    )
    .all_bound_checked(&[]);
    Checked::default("device-mesh normals", &normals_source())
        .check(
            "Nrm",
            size_of::<Nrm>(),
            &[
                ("cap", at!(Nrm, cap)),
                ("ny1", at!(Nrm, ny1)),
                ("nz1", at!(Nrm, nz1)),
                ("x0", at!(Nrm, x0)),
                ("shape", at!(Nrm, shape)),
                ("wrap", at!(Nrm, wrap)),
                ("res", at!(Nrm, res)),
                ("sign", at!(Nrm, sign)),
                ("cell", at!(Nrm, cell)),
                ("_pad", at!(Nrm, _pad)),
            ],
        )
        .all_bound_checked(&[]);
}

#[test]
fn the_marching_cubes_table_offsets_follow_the_tables() {
    use super::mc::*;
    use crate::cpu::mc_tables as t;
    let lens = [
        t::TRI_COUNT.len(),
        t::TRI_EDGES.len() * t::MAX_TRIS,
        t::CAP_COUNT.iter().flatten().count(),
        t::CAP_TRIS.iter().flatten().count() * t::MAX_CAP_TRIS,
        t::FACE_CORNERS.len(),
        t::EDGE_LOW.len(),
    ];
    let starts = [
        TRI_COUNT_AT,
        TRI_EDGES_AT,
        CAP_COUNT_AT,
        CAP_TRIS_AT,
        FACE_CORNERS_AT,
        EDGE_LOW_AT,
        TABLE_WORDS,
    ];
    for (i, len) in lens.iter().enumerate() {
        assert_eq!(starts[i] + len, starts[i + 1], "table {i}");
    }
    let words = table_words();
    assert_eq!(words.len(), TABLE_WORDS.div_ceil(4) * 4);
    assert_eq!(words[TRI_EDGES_AT - 1], t::TRI_COUNT[255] as u32);
    assert_eq!(words[EDGE_LOW_AT..TABLE_WORDS], t::EDGE_LOW.map(u32::from));
}

#[test]
fn the_scan_kernels_validate_and_match_level() {
    use super::scan::Level as L;
    Checked::default("prefix sum", &super::scan::shader_source())
        .check(
            "Level",
            size_of::<L>(),
            &[
                ("n", at!(L, n)),
                ("wg_x", at!(L, wg_x)),
                ("_pad0", at!(L, _pad0)),
                ("_pad1", at!(L, _pad1)),
            ],
        )
        .all_bound_checked(&[]);
}
