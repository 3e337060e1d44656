use super::*;
use std::mem::offset_of;

fn header(steps: u64) -> LogHeader {
    LogHeader {
        scenario: "t".into(),
        dt: 0.0005,
        steps,
        log_every: 1,
        parents: vec![None, Some(0)],
        slots: vec![None, Some((100.0, 1.5))],
        level: "dynamic".into(),
        events: Vec::new(),
        changes: Vec::new(),
    }
}

/// A log of steps `0..=upto` whose entries differ in every field.
fn log_bytes(steps: u64, upto: u64) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut w = LogWriter::new(&mut bytes, &header(steps)).unwrap();
    for k in 0..=upto {
        let entries = (0..2).map(|i| distinct(k, i)).collect();
        w.write(&StepRecord { step: k, entries }).unwrap();
    }
    w.flush().unwrap();
    drop(w);
    bytes
}

fn distinct(k: u64, i: u32) -> LogEntry {
    let b = k as f64 * 100.0 + f64::from(i) * 1000.0;
    let mut e = LogEntry::default();
    let s = &mut e.state;
    (s.x, s.y, s.theta, s.v, s.w, s.a_v, s.a_w) =
        (b + 1., b + 2., b + 3., b + 4., b + 5., b + 6., b + 7.);
    let c = &mut e.cmd;
    (c.step, c.robot, c.mode) = (k, i, 3);
    (c.v_d, c.w_d, c.r_v, c.r_w) = (b + 8., b + 9., b + 10., b + 11.);
    (c.tau_l, c.tau_a, c.m_hat, c.i_hat) = (b + 12., b + 13., b + 14., b + 15.);
    (c.parent_age, c.link_fate) = (k + 16, u64::MAX - k);
    e
}

#[test]
fn log_round_trips_header_and_records_and_ends_complete() {
    let bytes = log_bytes(2, 2);
    let mut r = LogReader::new(bytes.as_slice()).unwrap();
    assert_eq!(r.header, header(2));
    let mut recs = Vec::new();
    while let Some(rec) = r.next_record().unwrap() {
        recs.push(rec);
    }
    assert_eq!(r.end(), Some(LogEnd::Complete));
    assert_eq!(recs.len(), 3);
    for (k, rec) in recs.iter().enumerate() {
        assert_eq!(rec.step, k as u64);
        assert_eq!(
            rec.entries,
            vec![distinct(k as u64, 0), distinct(k as u64, 1)]
        );
    }
}

#[test]
fn entry_fields_are_the_repr_c_layout_of_log_entry() {
    assert_eq!(std::mem::size_of::<LogEntry>(), ENTRY_BYTES);
    let s = offset_of!(LogEntry, state);
    let c = offset_of!(LogEntry, cmd);
    let want = [
        s + offset_of!(RobotState, x),
        s + offset_of!(RobotState, y),
        s + offset_of!(RobotState, theta),
        s + offset_of!(RobotState, v),
        s + offset_of!(RobotState, w),
        s + offset_of!(RobotState, a_v),
        s + offset_of!(RobotState, a_w),
        c + offset_of!(Command, step),
        c + offset_of!(Command, robot),
        c + offset_of!(Command, mode),
        c + offset_of!(Command, v_d),
        c + offset_of!(Command, w_d),
        c + offset_of!(Command, r_v),
        c + offset_of!(Command, r_w),
        c + offset_of!(Command, tau_l),
        c + offset_of!(Command, tau_a),
        c + offset_of!(Command, m_hat),
        c + offset_of!(Command, i_hat),
        c + offset_of!(Command, parent_age),
        c + offset_of!(Command, link_fate),
    ];
    let got: Vec<usize> = ENTRY_FIELDS.iter().map(|f| f.offset).collect();
    assert_eq!(got, want);
}

#[test]
fn every_field_is_written_at_its_declared_offset() {
    let e = distinct(4, 1);
    let mut buf = Vec::new();
    encode(&e, &mut buf);
    assert_eq!(buf.len(), ENTRY_BYTES);
    let at = |name: &str| ENTRY_FIELDS.iter().find(|f| f.name == name).unwrap().offset;
    let f8 = |name: &str| f64::from_le_bytes(buf[at(name)..at(name) + 8].try_into().unwrap());
    let u8_ = |name: &str| u64::from_le_bytes(buf[at(name)..at(name) + 8].try_into().unwrap());
    let u4 = |name: &str| u32::from_le_bytes(buf[at(name)..at(name) + 4].try_into().unwrap());
    assert_eq!(f8("x"), e.state.x);
    assert_eq!(f8("a_w"), e.state.a_w);
    assert_eq!(f8("theta"), e.state.theta);
    assert_eq!(u8_("cmd_step"), 4);
    assert_eq!(u4("robot"), 1);
    assert_eq!(u4("mode"), 3);
    assert_eq!(f8("v_d"), e.cmd.v_d);
    assert_eq!(f8("r_w"), e.cmd.r_w);
    assert_eq!(f8("tau_a"), e.cmd.tau_a);
    assert_eq!(f8("i_hat"), e.cmd.i_hat);
    assert_eq!(u8_("parent_age"), e.cmd.parent_age);
    assert_eq!(u8_("link_fate"), e.cmd.link_fate);
    assert_eq!(decode(&buf), e);
}

#[test]
fn records_start_at_an_aligned_offset_named_in_the_prefix() {
    let bytes = log_bytes(2, 2);
    let data = u64::from_le_bytes(bytes[8..16].try_into().unwrap()) as usize;
    assert_eq!(data % 8, 0);
    assert_eq!((bytes.len() - data) % header(2).record_bytes(), 0);
    let json: serde_json::Value = serde_json::from_slice(&bytes[16..data]).unwrap();
    assert_eq!(json["version"], 2);
    assert_eq!(json["record_bytes"], 8 + 2 * 152);
    assert_eq!(json["robots"][1]["parent"], 0);
    assert_eq!(
        u64::from_le_bytes(bytes[data..data + 8].try_into().unwrap()),
        0
    );
}

#[test]
fn a_torn_log_yields_every_complete_record_and_says_where_it_ends() {
    let mut bytes = log_bytes(10, 5);
    bytes.truncate(bytes.len() - 7);
    let mut r = LogReader::new(bytes.as_slice()).unwrap();
    let mut n = 0;
    while r.next_record().unwrap().is_some() {
        n += 1;
    }
    assert_eq!(n, 5);
    let end = r.end().unwrap();
    let want = LogEnd::Torn {
        last_step: Some(4),
        trailing_bytes: header(10).record_bytes() - 7,
    };
    assert_eq!(end, want);
    assert!(end.describe(10).unwrap().contains("ends at step 4 of 10"));
}

#[test]
fn a_log_that_stops_on_a_record_boundary_is_stopped_not_complete() {
    let bytes = log_bytes(10, 5);
    let mut r = LogReader::new(bytes.as_slice()).unwrap();
    while r.next_record().unwrap().is_some() {}
    assert_eq!(r.end(), Some(LogEnd::Stopped { last_step: Some(5) }));
}

#[test]
fn a_file_that_is_not_a_log_or_of_another_version_is_refused() {
    let bytes = b"NOTALOG!\0\0\0\0".to_vec();
    assert!(matches!(
        LogReader::new(bytes.as_slice()),
        Err(LogError::Magic(_))
    ));
    // An empty file is described as empty, a short one by the bytes it has.
    let e = LogReader::new(&b""[..]).err().unwrap();
    assert!(matches!(e, LogError::Empty), "{e}");
    assert!(e.to_string().contains("empty (0 bytes)"), "{e}");
    let e = LogReader::new(&b"FM"[..]).err().unwrap();
    assert!(e.to_string().contains("first bytes are [70, 77]"), "{e}");
    let mut v1 = b"FMLOG\0\0\x01".to_vec();
    v1.extend_from_slice(&[9, 0, 0, 0, 1, 2, 3]);
    let e = LogReader::new(v1.as_slice()).err().unwrap();
    assert!(matches!(e, LogError::Legacy));
    assert!(e.to_string().contains("format-1"));
    let mut v9 = log_bytes(1, 1);
    v9[7] = 9;
    assert!(matches!(
        LogReader::new(v9.as_slice()),
        Err(LogError::Version(9))
    ));
}

#[test]
fn a_record_with_a_step_out_of_order_is_reported_as_corrupt() {
    let mut bytes = log_bytes(10, 3);
    let data = u64::from_le_bytes(bytes[8..16].try_into().unwrap()) as usize;
    let r2 = data + 2 * header(10).record_bytes();
    bytes[r2..r2 + 8].copy_from_slice(&1u64.to_le_bytes());
    let mut r = LogReader::new(bytes.as_slice()).unwrap();
    assert!(r.next_record().unwrap().is_some());
    assert!(r.next_record().unwrap().is_some());
    assert!(matches!(
        r.next_record(),
        Err(LogError::Record { index: 2, .. })
    ));
}
