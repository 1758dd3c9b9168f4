// Counter-based random numbers for the sense-axis noise: Threefry-2x32 with 20 rounds, turned
// into normals by Box-Muller (`normals`, in noise_f32.wgsl or noise_f64.wgsl after this file).
// Keep in sync with src/physics/model/noise.rs (`threefry`). The rounds are unrolled: lavapipe counts
// every loop iteration of an invocation against a cap of 65,535.

const PARITY: u32 = 0x1BD11BDAu;

fn rotl(x: u32, r: u32) -> u32 {
    return (x << r) | (x >> (32u - r));
}

// Four Threefry rounds with rotations r.
fn rounds4(x: vec2<u32>, r: vec4<u32>) -> vec2<u32> {
    var x0 = x.x;
    var x1 = x.y;
    x0 += x1; x1 = rotl(x1, r.x); x1 ^= x0;
    x0 += x1; x1 = rotl(x1, r.y); x1 ^= x0;
    x0 += x1; x1 = rotl(x1, r.z); x1 ^= x0;
    x0 += x1; x1 = rotl(x1, r.w); x1 ^= x0;
    return vec2<u32>(x0, x1);
}

fn threefry(c: vec2<u32>, k: vec2<u32>) -> vec2<u32> {
    let ks = vec3<u32>(k.x, k.y, PARITY ^ k.x ^ k.y);
    let ra = vec4<u32>(13u, 15u, 26u, 6u);
    let rb = vec4<u32>(17u, 29u, 16u, 24u);
    var x = c + ks.xy;
    x = rounds4(x, ra) + vec2<u32>(ks.y, ks.z + 1u);
    x = rounds4(x, rb) + vec2<u32>(ks.z, ks.x + 2u);
    x = rounds4(x, ra) + vec2<u32>(ks.x, ks.y + 3u);
    x = rounds4(x, rb) + vec2<u32>(ks.y, ks.z + 4u);
    x = rounds4(x, ra) + vec2<u32>(ks.z, ks.x + 5u);
    return x;
}

// Entry point for the tests: invocation i writes threefry((i, j), key) and its two normals to
// `sums[6i..6i + 6]` (each word as two exact 16-bit halves), for key = (keys[0], keys[1]) and
// j = keys[2].
@compute @workgroup_size(64)
fn rng_check(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= chunk.rings {
        return;
    }
    let r = threefry(vec2<u32>(id.x, keys[2]), vec2<u32>(keys[0], keys[1]));
    let z = normals(r);
    let o = 6u * id.x;
    sums[o] = real(r.x & 0xffffu);
    sums[o + 1u] = real(r.x >> 16u);
    sums[o + 2u] = real(r.y & 0xffffu);
    sums[o + 3u] = real(r.y >> 16u);
    sums[o + 4u] = z.x;
    sums[o + 5u] = z.y;
}
