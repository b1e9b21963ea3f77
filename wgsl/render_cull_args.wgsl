// wgsl/render_cull_args.wgsl: the hardware form of culling (src/render/device_cull.rs). After
// a geometry pass has drawn the occlusion boxes of the next layer, and their queries are
// resolved into `results` on the device, this kernel turns them into the instance counts of
// that layer's indirect draws: a block keeps its count when its box had a visible sample and
// so did box 0, the box of every cell not yet drawn; else it draws nothing. Blocks past the
// queries' limit (query NONE) follow box 0 alone, as the software form draws them untested.
// Nothing comes back to the host.

struct Layer {
    // First slot of the layer's blocks, and how many.
    slot0: u32,
    count: u32,
    _pad0: u32,
    _pad1: u32,
}

const NONE: u32 = 0xffffffffu;

@group(0) @binding(0) var<uniform> layer: Layer;
// Samples that passed, per query: u64 as (low, high) words.
@group(0) @binding(1) var<storage, read> results: array<vec2<u32>>;
// Per slot: the query that decides it, or NONE.
@group(0) @binding(2) var<storage, read> query_of: array<u32>;
// Per slot: DrawIndirectArgs of its atoms, then of its bonds (vertex count, instance count,
// first vertex, first instance); the host fills in the full instance counts.
@group(0) @binding(3) var<storage, read_write> args: array<vec4<u32>>;

fn passed(q: u32) -> bool {
    let r = results[q];
    return (r.x | r.y) != 0u;
}

@compute @workgroup_size(64)
fn cull_args(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= layer.count) {
        return;
    }
    let slot = layer.slot0 + gid.x;
    let q = query_of[slot];
    let visible = passed(0u) && (q == NONE || passed(q));
    if (!visible) {
        args[2u * slot].y = 0u;
        args[2u * slot + 1u].y = 0u;
    }
}
