use super::*;
use approx::assert_relative_eq;

/// A small deterministic generator (xorshift) for positions.
fn positions(n: usize, seed: u64, span: f64) -> Vec<(f64, f64)> {
    let mut s = seed | 1;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| (span * (next() - 0.5), span * (next() - 0.5)))
        .collect()
}

/// The closest pair (a, b, distance) and each robot's smallest distance.
type Nearest = (Option<(u32, u32, f64)>, Vec<Option<f64>>);

/// Every pair's distance, by brute force: the closest pair and each robot's nearest under `h`.
fn brute(p: &[(f64, f64)], h: f64) -> Nearest {
    let mut best: Option<(u32, u32, f64)> = None;
    let mut each = vec![None; p.len()];
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = ((p[i].0 - p[j].0).powi(2) + (p[i].1 - p[j].1).powi(2)).sqrt();
            if d >= h {
                continue;
            }
            if best.is_none_or(|b| d < b.2) {
                best = Some((i as u32, j as u32, d));
            }
            for r in [i, j] {
                if each[r].is_none_or(|m: f64| d < m) {
                    each[r] = Some(d);
                }
            }
        }
    }
    (best, each)
}

#[test]
fn the_grid_finds_what_a_comparison_of_every_pair_finds() {
    for (n, span, seed) in [
        (2, 50.0, 1),
        (50, 400.0, 2),
        (400, 2000.0, 3),
        (300, -1e5, 4),
    ] {
        let p = positions(n, seed, span);
        let mut c = Contacts::new(vec![20.0; n], 0.01);
        c.push(0, |i| p[i]);
        let s = c.finish();
        let (best, each) = brute(&p, s.watch_px);
        assert_eq!(
            s.closest.map(|a| (a.a, a.b, a.distance_px)),
            best,
            "n = {n}"
        );
        let got: Vec<Option<f64>> = s.robots.iter().map(|r| r.min_distance_px).collect();
        assert_eq!(got, each, "n = {n}");
    }
}

#[test]
fn the_watch_distance_is_twice_the_widest_contact_distance() {
    let c = Contacts::new(vec![20.0, 5.0, 12.0], 0.01).finish();
    assert_relative_eq!(c.watch_px, 80.0);
    assert!(c.closest.is_none());
}

#[test]
fn robots_farther_apart_than_the_watch_distance_have_no_closest_approach() {
    let p = [(0.0, 0.0), (80.0, 0.0), (0.0, 200.0)];
    let mut c = Contacts::new(vec![20.0; 3], 0.5);
    c.push(0, |i| p[i]);
    let s = c.finish();
    assert!(s.closest.is_none());
    assert!(s.robots.iter().all(|r| r.min_distance_px.is_none()));
}

/// Robot 1 passes robot 0 at distance |x| along x, one step per x.
fn passing(xs: &[f64], half_tracks: Vec<f64>) -> ContactSummary {
    let mut c = Contacts::new(half_tracks, 0.1);
    for (k, &x) in xs.iter().enumerate() {
        let p = [(0.0, 0.0), (x, 0.0), (1e4, 1e4)];
        c.push(k as u64 + 3, |i| p[i]);
    }
    c.finish()
}

#[test]
fn a_pair_touching_over_consecutive_steps_is_one_contact_and_a_second_touch_another() {
    // Contact below 40 px: steps 4-6 (30, 10, 35), apart at 7 (50), touching again at 8 (20).
    let s = passing(&[60.0, 30.0, 10.0, 35.0, 50.0, 20.0, 90.0], vec![20.0; 3]);
    assert_eq!(s.contacts.len(), 2);
    let (c0, c1) = (s.contacts[0], s.contacts[1]);
    assert_eq!((c0.a, c0.b, c0.first_step), (0, 1, 4));
    assert_relative_eq!(c0.duration_s, 0.3, epsilon = 1e-12);
    assert_relative_eq!(c0.min_distance_px, 10.0);
    assert_relative_eq!(c0.t, 0.4, epsilon = 1e-12);
    assert_eq!(c0.at, [15.0, 0.0]);
    assert_eq!(c1.first_step, 8);
    assert_relative_eq!(c1.duration_s, 0.1, epsilon = 1e-12);
    assert_eq!(s.robots[0].contacts, 2);
    assert_eq!(s.robots[1].contacts, 2);
    assert_eq!(s.robots[2].contacts, 0);
    assert_relative_eq!(s.robots[1].contact_s, 0.4, epsilon = 1e-12);
    let closest = s.closest.expect("they came close");
    assert_eq!((closest.a, closest.b, closest.step), (0, 1, 5));
    assert_relative_eq!(closest.distance_px, 10.0);
    assert_eq!(s.robots[1].nearest, Some(0));
    assert!(s.robots[2].min_distance_px.is_none());
}

#[test]
fn contact_is_below_the_sum_of_the_two_half_tracks() {
    // Half tracks 5 and 10: contact below 15 px, not at 20.
    let s = passing(&[20.0, 14.9, 15.0], vec![5.0, 10.0, 5.0]);
    assert_eq!(s.contacts.len(), 1);
    assert_eq!(s.contacts[0].first_step, 4);
    assert_relative_eq!(s.contacts[0].duration_s, 0.1, epsilon = 1e-12);
}

#[test]
fn contacts_beyond_the_cap_are_counted_not_listed() {
    let mut c = Contacts::new(vec![20.0; 2], 0.1);
    for k in 0..2 * MAX_CONTACTS as u64 + 10 {
        let x = if k % 2 == 0 { 1.0 } else { 100.0 };
        let p = [(0.0, 0.0), (x, 0.0)];
        c.push(k, |i| p[i]);
    }
    let s = c.finish();
    assert_eq!(s.contacts.len(), MAX_CONTACTS);
    assert_eq!(s.unlisted, 5);
    assert_eq!(s.robots[0].contacts, MAX_CONTACTS as u64 + 5);
}

#[test]
fn a_robot_at_a_non_finite_position_is_left_out() {
    let p = [
        (0.0, 0.0),
        (f64::NAN, 0.0),
        (f64::INFINITY, 1.0),
        (30.0, 0.0),
    ];
    let mut c = Contacts::new(vec![20.0; 4], 0.1);
    c.push(0, |i| p[i]);
    let s = c.finish();
    assert_eq!(s.contacts.len(), 1);
    assert_eq!((s.contacts[0].a, s.contacts[0].b), (0, 3));
    assert!(s.robots[1].min_distance_px.is_none());
    assert!(s.robots[2].min_distance_px.is_none());
}

/// `n` robots on random walks of `speed` px a step for `steps` steps, from `positions`.
fn walks(n: usize, steps: usize, span: f64, speed: f64) -> Vec<Vec<(f64, f64)>> {
    let mut p = positions(n, 7, span);
    let kicks = positions(n * steps, 9, 2.0 * speed);
    (0..steps)
        .map(|k| {
            for (i, q) in p.iter_mut().enumerate() {
                let d = kicks[k * n + i];
                *q = (q.0 + d.0, q.1 + d.1);
            }
            p.clone()
        })
        .collect()
}

/// The tracker over `frames` against every pair of every frame: the closest approach (earliest
/// step at the smallest distance) and each robot's smallest distance.
fn matches_every_pair(frames: &[Vec<(f64, f64)>]) {
    let n = frames[0].len();
    let mut c = Contacts::new(vec![20.0; n], 0.01);
    let mut best: Option<(f64, u64, u32, u32)> = None;
    let mut each: Vec<Option<f64>> = vec![None; n];
    for (k, p) in frames.iter().enumerate() {
        c.push(k as u64, |i| p[i]);
        let (b, e) = brute(p, 80.0);
        if let Some((a, bb, d)) = b
            && best.is_none_or(|x| d < x.0)
        {
            best = Some((d, k as u64, a, bb));
        }
        for (m, v) in each.iter_mut().zip(e) {
            if let Some(v) = v
                && m.is_none_or(|m| v < m)
            {
                *m = Some(v);
            }
        }
    }
    let s = c.finish();
    let got = s.closest.map(|a| (a.distance_px, a.step, a.a, a.b));
    assert_eq!(got, best);
    let mins: Vec<Option<f64>> = s.robots.iter().map(|r| r.min_distance_px).collect();
    assert_eq!(mins, each);
}

#[test]
fn the_neighbour_list_finds_every_close_pair_of_robots_on_the_move() {
    // Slow walkers (the list lasts many steps) and fast ones (rebuilt at every step).
    matches_every_pair(&walks(200, 300, 1500.0, 1.0));
    matches_every_pair(&walks(60, 40, 600.0, 30.0));
}

#[test]
fn robots_piled_up_are_searched_afresh_every_step_and_give_the_same() {
    // 100 robots within 30 px: 4,950 pairs, more than CROWDED per robot.
    let frames = walks(100, 20, 30.0, 0.5);
    matches_every_pair(&frames);
    let mut c = Contacts::new(vec![20.0; 100], 0.01);
    c.push(0, |i| frames[0][i]);
    assert!(c.stale, "a pile of robots keeps no list");
    let s = c.finish();
    assert_eq!(
        (s.contacts.len(), s.unlisted),
        (MAX_CONTACTS, 4950 - MAX_CONTACTS as u64)
    );
}
