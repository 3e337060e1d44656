use super::fixture::{entry, write_log};
use super::rows::COLUMNS;
use super::*;
use std::collections::HashMap;

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn csv_rows(text: &str) -> Vec<HashMap<String, String>> {
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(head, COLUMNS);
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), head.len(), "{l}");
            head.iter()
                .map(|h| {
                    (
                        h.to_string(),
                        cells[head.iter().position(|x| x == h).unwrap()].to_string(),
                    )
                })
                .collect()
        })
        .collect()
}

#[test]
fn csv_holds_every_field_under_its_own_name_for_the_kept_steps() {
    let dir = tempfile::tempdir().unwrap();
    write_log(dir.path(), 10, 10);
    let x = export(dir.path(), Format::Csv, 5).unwrap();
    assert_eq!((x.count, x.end), (6, LogEnd::Complete));
    let rows = csv_rows(&std::fs::read_to_string(&x.path).unwrap());
    assert_eq!(rows.len(), 6); // steps 0, 5, 10; two robots each
    let r = &rows[3]; // step 5, the follower
    let e = entry(5, 1);
    let f = |k: &str| r[k].parse::<f64>().unwrap().to_bits();
    assert_eq!(
        (r["step"].as_str(), r["t"].as_str(), r["robot"].as_str()),
        ("5", "0.0025", "1")
    );
    assert_eq!(r["parent"], "0");
    let (s, c) = (&e.state, &e.cmd);
    for (k, v) in [
        ("x", s.x),
        ("y", s.y),
        ("theta", s.theta),
        ("v", s.v),
        ("w", s.w),
        ("a_v", s.a_v),
        ("a_w", s.a_w),
        ("v_d", c.v_d),
        ("w_d", c.w_d),
        ("r_v", c.r_v),
        ("r_w", c.r_w),
        ("tau_l", c.tau_l),
        ("tau_a", c.tau_a),
        ("m_hat", c.m_hat),
        ("i_hat", c.i_hat),
    ] {
        assert_eq!(f(k), v.to_bits(), "{k}");
    }
    assert_eq!((r["mode"].as_str(), r["parent_age"].as_str()), ("3", "2"));
    assert_eq!(
        (r["link_dropped"].as_str(), r["link_delay"].as_str()),
        ("0", "2")
    );
    let (l, phi) = agents::separation_bearing(&e.state, &entry(5, 0).state);
    assert_eq!(f("l"), l.to_bits());
    assert_eq!(f("err_l"), (l - 100.0).to_bits());
    assert_eq!(
        f("err_phi"),
        agents::wrap(phi - std::f64::consts::FRAC_PI_2).to_bits()
    );
    let leader = &rows[2];
    for k in [
        "parent",
        "link_dropped",
        "link_delay",
        "l",
        "phi",
        "err_l",
        "err_phi",
    ] {
        assert_eq!(leader[k], "", "{k}");
    }
    assert_eq!(names(dir.path()), ["log.bin", "log.csv"]);
}

#[test]
fn a_dropped_message_has_no_delay() {
    let dir = tempfile::tempdir().unwrap();
    write_log(dir.path(), 3, 3);
    let x = export(dir.path(), Format::Csv, 1).unwrap();
    let rows = csv_rows(&std::fs::read_to_string(&x.path).unwrap());
    assert_eq!(
        (
            rows[7]["link_dropped"].as_str(),
            rows[7]["link_delay"].as_str()
        ),
        ("1", "")
    );
}

#[test]
fn a_torn_log_exports_every_complete_step_and_says_where_it_ends() {
    let dir = tempfile::tempdir().unwrap();
    write_log(dir.path(), 10, 6);
    let path = dir.path().join("log.bin");
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.truncate(bytes.len() - 5);
    std::fs::write(&path, bytes).unwrap();
    for format in [Format::Csv, Format::Parquet, Format::Mcap] {
        let x = export(dir.path(), format, 1).unwrap();
        assert!(
            matches!(
                x.end,
                LogEnd::Torn {
                    last_step: Some(5),
                    ..
                }
            ),
            "{:?}",
            x.end
        );
    }
    let text = std::fs::read_to_string(dir.path().join("log.csv")).unwrap();
    assert_eq!(text.lines().count(), 1 + 6 * 2);
}

#[test]
fn parquet_holds_a_row_per_step_and_robot() {
    use ::parquet::file::reader::{FileReader, SerializedFileReader};
    use ::parquet::record::RowAccessor;
    let dir = tempfile::tempdir().unwrap();
    write_log(dir.path(), 20, 20);
    let x = export(dir.path(), Format::Parquet, 2).unwrap();
    assert_eq!(x.count, 22);
    let r = SerializedFileReader::new(std::fs::File::open(&x.path).unwrap()).unwrap();
    let meta = r.metadata().file_metadata();
    assert_eq!(meta.num_rows(), 22);
    let cols: Vec<&str> = meta
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name())
        .collect();
    assert_eq!(cols, COLUMNS);
    let row = r.get_row_iter(None).unwrap().nth(3).unwrap().unwrap();
    let e = entry(2, 1);
    assert_eq!(row.get_double(4).unwrap().to_bits(), e.state.x.to_bits());
    assert_eq!(row.get_double(1).unwrap(), 0.001);
}

#[test]
fn mcap_has_every_channel_with_a_message_per_kept_step() {
    use foxglove::Decode;
    use foxglove::messages::{PoseInFrame, SceneUpdate};
    let dir = tempfile::tempdir().unwrap();
    write_log(dir.path(), 9, 9);
    let x = export(dir.path(), Format::Mcap, 3).unwrap();
    let bytes = std::fs::read(&x.path).unwrap();
    let mut counts: HashMap<String, u64> = HashMap::new();
    let mut last_pose = None;
    let mut scenes = Vec::new();
    for m in ::mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "protobuf");
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "protobuf");
        match m.channel.topic.as_str() {
            "/robot_1/pose" => {
                assert_eq!(schema.name, "foxglove.PoseInFrame");
                last_pose = Some((m.log_time, PoseInFrame::decode(&m.data[..]).unwrap()));
            }
            "/scene" => {
                assert_eq!(schema.name, "foxglove.SceneUpdate");
                scenes.push(SceneUpdate::decode(&m.data[..]).unwrap());
            }
            _ => {}
        }
    }
    let want: HashMap<String, u64> = [
        "/tf",
        "/scene",
        "/links",
        "/robot_0/pose",
        "/robot_0/command",
        "/robot_1/pose",
        "/robot_1/command",
        "/robot_1/error",
    ]
    .iter()
    .map(|t| ((*t).to_string(), 4))
    .collect();
    assert_eq!(counts, want);
    assert_eq!(x.count, 4 * 8);
    let (t, pose) = last_pose.unwrap();
    assert_eq!(t, 9 * 500_000);
    let p = pose.pose.unwrap().position.unwrap();
    assert_eq!(p.x.to_bits(), entry(9, 1).state.x.to_bits());
    // Bodies of both robots and the follower's ghost slot, 100 px to its parent's left.
    let ids: Vec<&str> = scenes[3].entities.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["robot_0", "robot_1", "slot_1"]);
    let leader = entry(9, 0).state;
    let slot = scenes[3].entities[2].cubes[0]
        .pose
        .unwrap()
        .position
        .unwrap();
    let (s, c) = leader.theta.sin_cos();
    assert!((slot.x - (leader.x - 100.0 * s)).abs() < 1e-9);
    assert!((slot.y - (leader.y + 100.0 * c)).abs() < 1e-9);
    assert_eq!(
        scenes[3].entities[1].lines.len(),
        1,
        "the line to the parent"
    );
}

#[test]
fn the_same_log_gives_the_same_export_bytes() {
    for format in [Format::Csv, Format::Parquet, Format::Mcap] {
        let bytes = || {
            let dir = tempfile::tempdir().unwrap();
            write_log(dir.path(), 5, 5);
            std::fs::read(export(dir.path(), format, 1).unwrap().path).unwrap()
        };
        assert_eq!(bytes(), bytes(), "{format:?}");
    }
}

#[test]
fn a_missing_or_corrupt_log_leaves_no_file_and_a_zero_stride_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let e = export(dir.path(), Format::Csv, 1).unwrap_err();
    assert!(matches!(e, ExportError::Log { .. }) && e.is_bad_input());
    assert!(matches!(
        export(dir.path(), Format::Csv, 0),
        Err(ExportError::ZeroStride)
    ));
    assert!(names(dir.path()).is_empty());
    std::fs::write(dir.path().join("log.bin"), b"FMLOG\0\0\x01junkjunk").unwrap();
    let e = export(dir.path(), Format::Mcap, 1).unwrap_err();
    assert!(e.to_string().contains("format-1"), "{e}");
    assert_eq!(names(dir.path()), ["log.bin"]);
}
