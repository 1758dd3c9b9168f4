// Two standard normals from two random words (Box-Muller) in f32. Keep in sync with
// `box_muller` in src/physics/model/noise.rs.
fn normals(r: vec2<u32>) -> vec2<real> {
    let scale = 1.0 / 16777216.0;
    let u1 = (f32(r.x >> 8u) + 0.5) * scale;
    let u2 = f32(r.y >> 8u) * scale;
    let radius = sqrt(-2.0 * log(u1));
    let angle = 6.2831855 * u2;
    return vec2<real>(radius * cos(angle), radius * sin(angle));
}
