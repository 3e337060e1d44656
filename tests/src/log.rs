//! Reading a format-2 `log.bin` straight from its bytes (docs/log-format.md), independently of
//! the formation crates, and the follower errors of control-laws.md eq 1 computed another way.

/// Where the records of a format-2 log start.
pub fn data_offset(log: &[u8]) -> usize {
    u64::from_le_bytes(log[8..16].try_into().unwrap()) as usize
}

/// The JSON header of a format-2 log.
pub fn header(log: &[u8]) -> serde_json::Value {
    serde_json::from_slice(log[16..data_offset(log)].trim_ascii_end()).expect("the JSON header")
}

/// x, y, theta of every robot at every logged step, read straight from the bytes (docs/log-format.md).
pub fn poses(log: &[u8], robots: usize) -> Vec<(u64, Vec<[f64; 3]>)> {
    let rec = 8 + robots * 152;
    let f = |b: &[u8], at: usize| f64::from_le_bytes(b[at..at + 8].try_into().unwrap());
    log[data_offset(log)..]
        .chunks_exact(rec)
        .map(|r| {
            let step = u64::from_le_bytes(r[..8].try_into().unwrap());
            let p = (0..robots)
                .map(|i| {
                    let e = 8 + i * 152;
                    [f(r, e), f(r, e + 8), f(r, e + 16)]
                })
                .collect();
            (step, p)
        })
        .collect()
}

/// Follower `i`'s errors `(l - l_d, wrap(phi - phi_d))` in its parent's frame (control-laws.md
/// eq 1), computed by rotating the offset, not as the metrics do.
pub fn errors(own: [f64; 3], parent: [f64; 3], l_d: f64, phi_d: f64) -> (f64, f64) {
    let (dx, dy) = (own[0] - parent[0], own[1] - parent[1]);
    let (s, c) = parent[2].sin_cos();
    let (bx, by) = (c * dx + s * dy, -s * dx + c * dy);
    let mut e = by.atan2(bx) - phi_d;
    while e > std::f64::consts::PI {
        e -= std::f64::consts::TAU;
    }
    while e <= -std::f64::consts::PI {
        e += std::f64::consts::TAU;
    }
    (bx.hypot(by) - l_d, e)
}
