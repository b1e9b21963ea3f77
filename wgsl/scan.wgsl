// wgsl/scan.wgsl: exclusive prefix sums of u32, in place (src/gpu/scan.rs plans the levels).
//
// `scan_blocks` scans each block of BLOCK = WG · ITEMS values and writes the block's total to
// `sums`; the totals are scanned the same way one level up, and `add_sums` adds each block's
// scanned total back to its values. A level of one block leaves the grand total in sums[0].

struct Level {
    n: u32,
    wg_x: u32,
    _pad0: u32,
    _pad1: u32,
}

// WG (lanes per workgroup), ITEMS (values per lane) and BLOCK are prepended by src/gpu/scan.rs.

@group(0) @binding(0) var<uniform> level: Level;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;

var<workgroup> part: array<u32, WG>;

@compute @workgroup_size(WG)
fn scan_blocks(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let block = wid.x + wid.y * level.wg_x;
    if (block * BLOCK >= level.n) {
        return;
    }
    let base = block * BLOCK + lane * ITEMS;
    var mine: array<u32, ITEMS>;
    var total = 0u;
    for (var i = 0u; i < ITEMS; i++) {
        var x = 0u;
        if (base + i < level.n) {
            x = data[base + i];
        }
        mine[i] = total;
        total += x;
    }
    part[lane] = total;
    workgroupBarrier();
    // Hillis–Steele: after step s, part[l] holds the sum of lanes l − 2^s + 1 ..= l.
    for (var off = 1u; off < WG; off <<= 1u) {
        var t = 0u;
        if (lane >= off) {
            t = part[lane - off];
        }
        workgroupBarrier();
        part[lane] += t;
        workgroupBarrier();
    }
    let before = part[lane] - total;
    for (var i = 0u; i < ITEMS; i++) {
        if (base + i < level.n) {
            data[base + i] = before + mine[i];
        }
    }
    if (lane == WG - 1u) {
        sums[block] = part[lane];
    }
}

@compute @workgroup_size(WG)
fn add_sums(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let block = wid.x + wid.y * level.wg_x;
    if (block * BLOCK >= level.n) {
        return;
    }
    let add = sums[block];
    let base = block * BLOCK + lane * ITEMS;
    for (var i = 0u; i < ITEMS; i++) {
        if (base + i < level.n) {
            data[base + i] += add;
        }
    }
}
