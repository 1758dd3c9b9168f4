//! The columns and values of a `gyroscan response` CSV, shared by its writer
//! ([`crate::analyses::response::table`]) and its plotter ([`super::picture::render_response`]).

/// What a row is: a point of the averaged equations, or of the up- or down-sweep.
pub const SOURCE: &str = "source";
pub const DRIVE_FREQUENCY: &str = "drive_frequency";
pub const BRANCH: &str = "branch";
/// `point` or `saddle_node`.
pub const KIND: &str = "kind";
pub const R_X: &str = "r_x";
pub const R_Y: &str = "r_y";
pub const THETA_X: &str = "theta_x";
pub const THETA_Y: &str = "theta_y";
pub const STABLE: &str = "stable";
pub const STATUS: &str = "status";

/// The columns after `source` and the second axis (when the grid has one).
pub const AFTER_AXIS: [&str; 9] =
    [DRIVE_FREQUENCY, BRANCH, KIND, R_X, R_Y, THETA_X, THETA_Y, STABLE, STATUS];

/// Values of `source`.
pub const AVERAGED: &str = "averaged";
pub const SWEEP_UP: &str = "sweep_up";
pub const SWEEP_DOWN: &str = "sweep_down";
/// Values of `kind`.
pub const POINT: &str = "point";
pub const SADDLE_NODE: &str = "saddle_node";

/// The header of a response CSV, with the second axis `axis` if any.
pub fn header(axis: Option<&str>) -> Vec<String> {
    std::iter::once(SOURCE).chain(axis).chain(AFTER_AXIS).map(String::from).collect()
}

/// Whether a CSV header is that of a response CSV, and if so its second axis (`Some(None)`
/// without one).
pub fn second_axis(header: &[String]) -> Option<Option<&str>> {
    let axis = match header.len() {
        n if n == AFTER_AXIS.len() + 1 => None,
        n if n == AFTER_AXIS.len() + 2 => Some(header[1].as_str()),
        _ => return None,
    };
    (*header == self::header(axis)).then_some(axis)
}
