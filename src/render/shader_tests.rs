//! Every WGSL module the renderer assembles, parsed and validated by naga in every variant,
//! and every struct it shares with Rust laid out against the `#[repr(C)]` struct (the helpers
//! are the engine's, `gpu/shader_tests.rs`). No device needed.

use std::mem::size_of;

use naga::valid::Capabilities;

use super::shaders::{self as render_shaders, Stage, Variant};
use super::uniforms as ru;
use crate::gpu::shader_tests::{at, Checked};

/// Every variant of the renderer's constants.
fn render_variants() -> Vec<Variant> {
    let mut v = Vec::new();
    for samples in [1, 4] {
        for ss in [1, 2] {
            for conservative_depth in [false, true] {
                v.push(Variant {
                    samples,
                    ss,
                    conservative_depth,
                });
            }
        }
    }
    v
}

#[test]
fn every_render_stage_validates_in_every_variant_and_matches_the_uniforms() {
    for v in render_variants() {
        let caps = if v.conservative_depth {
            Capabilities::default() | Capabilities::EARLY_DEPTH_TEST
        } else {
            Capabilities::default()
        };
        for stage in Stage::ALL {
            let src = render_shaders::source(stage, &v);
            if matches!(stage, Stage::Atoms | Stage::Bonds | Stage::Lattice) {
                assert_eq!(
                    src.contains("@builtin(sample_mask)") && !src.contains("//@MASK"),
                    v.samples > 1
                );
            }
            let mut m = Checked::new(&format!("{stage:?} {v:?}"), &src, caps);
            if stage == Stage::Post {
                m.check(
                    "Post",
                    size_of::<ru::Post>(),
                    &[
                        ("viewport", at!(ru::Post, viewport)),
                        ("lens", at!(ru::Post, lens)),
                        ("depth", at!(ru::Post, depth)),
                        ("cue", at!(ru::Post, cue)),
                        ("background", at!(ru::Post, background)),
                        ("flags", at!(ru::Post, flags)),
                    ],
                );
            } else {
                check_geometry(&mut m);
            }
            if stage == Stage::Lattice {
                m.check(
                    "Walk",
                    size_of::<ru::Walk>(),
                    &[
                        ("to_world", at!(ru::Walk, to_world)),
                        ("to_frac", at!(ru::Walk, to_frac)),
                        ("lo", at!(ru::Walk, lo)),
                        ("hi", at!(ru::Walk, hi)),
                        ("inner_lo", at!(ru::Walk, inner_lo)),
                        ("inner_hi", at!(ru::Walk, inner_hi)),
                        ("near_cut_lo", at!(ru::Walk, near_cut_lo)),
                        ("near_cut_hi", at!(ru::Walk, near_cut_hi)),
                        ("cut_lo", at!(ru::Walk, cut_lo)),
                        ("cut_hi", at!(ru::Walk, cut_hi)),
                        ("surface_lo", at!(ru::Walk, surface_lo)),
                        ("surface_hi", at!(ru::Walk, surface_hi)),
                        ("trace", at!(ru::Walk, trace)),
                        ("plus", at!(ru::Walk, plus)),
                        ("minus", at!(ru::Walk, minus)),
                        ("counts", at!(ru::Walk, counts)),
                        ("spread", at!(ru::Walk, spread)),
                    ],
                )
                .check(
                    "WalkSphere",
                    size_of::<ru::WalkSphere>(),
                    &[("centre", at!(ru::WalkSphere, centre)), ("at", at!(ru::WalkSphere, at))],
                )
                .check(
                    "WalkBond",
                    size_of::<ru::WalkBond>(),
                    &[
                        ("a", at!(ru::WalkBond, a)),
                        ("b", at!(ru::WalkBond, b)),
                        ("at", at!(ru::WalkBond, at)),
                        ("far", at!(ru::WalkBond, far)),
                    ],
                )
                .check(
                    "TraceTerm",
                    size_of::<ru::TraceTerm>(),
                    &[("k", at!(ru::TraceTerm, k)), ("p", at!(ru::TraceTerm, p))],
                );
            }
            m.all_bound_checked(&[]);
        }
    }
}

/// The structs of `wgsl/render_common.wgsl`.
fn check_geometry(m: &mut Checked) {
    use ru::{Block, Bond, Frame, Mesh, Site};
    m.check(
        "Frame",
        size_of::<Frame>(),
        &[
            ("view", at!(Frame, view)),
            ("proj", at!(Frame, proj)),
            ("viewport", at!(Frame, viewport)),
            ("lens", at!(Frame, lens)),
            ("depth", at!(Frame, depth)),
            ("light", at!(Frame, light)),
            ("material", at!(Frame, material)),
            ("cell", at!(Frame, cell)),
            ("origin", at!(Frame, origin)),
            ("reps", at!(Frame, reps)),
            ("counts", at!(Frame, counts)),
            ("cut_lo", at!(Frame, cut_lo)),
            ("cut_hi", at!(Frame, cut_hi)),
        ],
    )
    .check(
        "Block",
        size_of::<Block>(),
        &[
            ("lo", at!(Block, lo)),
            ("dims", at!(Block, dims)),
            ("box_lo", at!(Block, box_lo)),
            ("box_hi", at!(Block, box_hi)),
        ],
    )
    .check(
        "Site",
        size_of::<Site>(),
        &[
            ("pos", at!(Site, pos)),
            ("radius", at!(Site, radius)),
            ("color", at!(Site, color)),
        ],
    )
    .check(
        "BondItem",
        size_of::<Bond>(),
        &[
            ("a", at!(Bond, a)),
            ("radius", at!(Bond, radius)),
            ("b", at!(Bond, b)),
            ("pad", at!(Bond, _pad)),
            ("color_a", at!(Bond, color_a)),
            ("color_b", at!(Bond, color_b)),
            ("shift", at!(Bond, shift)),
        ],
    )
    .check(
        "MeshParams",
        size_of::<Mesh>(),
        &[
            ("origin", at!(Mesh, origin)),
            ("cell", at!(Mesh, cell)),
            ("repeat", at!(Mesh, repeat)),
            ("clip", at!(Mesh, clip)),
            ("clip_origin", at!(Mesh, clip_origin)),
            ("plus", at!(Mesh, plus)),
            ("minus", at!(Mesh, minus)),
            ("flags", at!(Mesh, flags)),
        ],
    );
}
