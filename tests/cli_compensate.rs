//! `wmps compensate` run as a program (INTERFACE.md).

use std::path::PathBuf;
use std::process::Command;
use wmps::compensation::{Compensator, CompensatorOptions, ReferenceState};
use wmps::frames::{Rotation, H, I, T};
use wmps::sensors::{Inclinometer, TiltReading, TiltSensorModel, ARCSEC};

struct Files {
    dir: PathBuf,
}

impl Files {
    fn new(name: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("wmps-cli-compensate-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Self { dir }
    }
    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}

impl Drop for Files {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn setup() -> (Rotation<T, I>, Rotation<H, T>, TiltReading) {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.0021, -0.0013, 1.2);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.003, 0.001, -0.4);
    let old = Inclinometer::default().predict(&(r_ti * r_ht)).unwrap();
    (r_ti, r_ht, old)
}

fn rows(r: &Rotation<impl wmps::frames::Frame, impl wmps::frames::Frame>) -> String {
    let m = r.matrix();
    format!(
        "[[{:?},{:?},{:?}],[{:?},{:?},{:?}],[{:?},{:?},{:?}]]",
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 0)],
        m[(2, 1)],
        m[(2, 2)]
    )
}

fn tilted(r_ti: &Rotation<T, I>, r_ht: &Rotation<H, T>, arcsec: f64) -> TiltReading {
    let q = Rotation::<H, H>::rx(arcsec * ARCSEC);
    Inclinometer::default()
        .predict(&(*r_ti * *r_ht * q))
        .unwrap()
}

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_wmps"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

fn inputs(f: &Files, csv: &str) -> (String, String, String) {
    let (r_ti, r_ht, old) = setup();
    let cal = format!(
        "{{ \"backend\": \"optimal\", \"rotation\": {}, \"roll\": 0, \"pitch\": 0, \"yaw\": 0, \"sigma\": null, \"postures\": [] }}",
        rows(&r_ti)
    );
    let reference = format!(
        "{{ \"rotation\": {}, \"inclinometer\": [{:?}, {:?}] }}",
        rows(&r_ht),
        old.alpha,
        old.beta
    );
    (
        f.write("cal.json", &cal).display().to_string(),
        f.write("ref.json", &reference).display().to_string(),
        f.write("readings.csv", csv).display().to_string(),
    )
}

#[test]
fn prints_status_and_compensated_rotation() {
    let (r_ti, r_ht, old) = setup();
    let r20 = tilted(&r_ti, &r_ht, 20.0);
    let r500 = tilted(&r_ti, &r_ht, 500.0);
    let csv = format!(
        "time,alpha,beta\n0.0,{:?},{:?}\n0.1,{:?},{:?}\n0.2,{:?},{:?}\n0.3,NaN,0\n0.15,{:?},{:?}\n0.4,0.5,0\n\n",
        old.alpha, old.beta, r20.alpha, r20.beta, r500.alpha, r500.beta, r20.alpha, r20.beta
    );
    let f = Files::new("ok");
    let (cal, reference, readings) = inputs(&f, &csv);
    let (code, out, err) = run(&[
        "compensate",
        "--calibration",
        &cal,
        "--reference",
        &reference,
        "--readings",
        &readings,
        "--filter",
        "none",
        "--stable",
        "10",
        "--limit",
        "100",
    ]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "time,status,r11,r12,r13,r21,r22,r23,r31,r32,r33");
    let status: Vec<&str> = lines[1..]
        .iter()
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(
        status,
        [
            "stable",
            "compensated",
            "recalibrate",
            "fault",
            "fault",
            "fault"
        ]
    );
    assert_eq!(lines[4], "0.3,fault,,,,,,,,,");
    // 0.15 is before 0.2, the last accepted time (the NaN row at 0.3 was not accepted).
    assert_eq!(lines[5], "0.15,fault,,,,,,,,,");
    // stable: exactly R_HT,old; compensated: eq. 15, as the library computes it.
    let parse =
        |l: &str| -> Vec<f64> { l.split(',').skip(2).map(|x| x.parse().unwrap()).collect() };
    let m = r_ht.matrix();
    let want: Vec<f64> = (0..3)
        .flat_map(|i| (0..3).map(move |j| m[(i, j)]))
        .collect();
    assert_eq!(parse(lines[1]), want);
    let reference_state = ReferenceState {
        rotation: r_ht,
        reading: old,
        translation: None,
    };
    let c = Compensator::new(r_ti, None, reference_state, CompensatorOptions::default()).unwrap();
    let r = c.compensate(&r20).unwrap().rotation;
    let m = r.matrix();
    let want: Vec<f64> = (0..3)
        .flat_map(|i| (0..3).map(move |j| m[(i, j)]))
        .collect();
    assert_eq!(parse(lines[2]), want);
}

#[test]
fn default_filter_and_thresholds_run() {
    let (r_ti, r_ht, old) = setup();
    let mut csv = String::from("time,alpha,beta\n");
    for k in 0..20 {
        let r = if k < 10 {
            old
        } else {
            tilted(&r_ti, &r_ht, 60.0)
        };
        csv.push_str(&format!("{},{:?},{:?}\n", k as f64 * 0.1, r.alpha, r.beta));
    }
    let f = Files::new("default");
    let (cal, reference, readings) = inputs(&f, &csv);
    let (code, out, err) = run(&[
        "compensate",
        "--calibration",
        &cal,
        "--reference",
        &reference,
        "--readings",
        &readings,
    ]);
    assert_eq!(code, 0, "{err}");
    let status: Vec<&str> = out
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(status.len(), 20);
    assert!(status[..10].iter().all(|s| *s == "stable"));
    // The median of 5 needs three tilted samples to switch.
    assert_eq!(status[11], "stable");
    assert!(
        status[12..].iter().all(|s| *s == "compensated"),
        "{status:?}"
    );
}

#[test]
fn bad_input_is_one_line_naming_the_item() {
    let (_, _, old) = setup();
    let f = Files::new("bad");
    let good_csv = format!("time,alpha,beta\n0,{:?},{:?}\n", old.alpha, old.beta);
    let cases: Vec<(String, Vec<&str>, &str)> = vec![
        (
            "t,a,b\n0,0,0\n".into(),
            vec![],
            "readings line 1: header is \"t,a,b\"",
        ),
        (String::new(), vec![], "readings: empty file"),
        (
            good_csv.clone(),
            vec!["--filter", "kalman"],
            "--filter: unknown filter \"kalman\"",
        ),
        (
            good_csv.clone(),
            vec!["--stable=-3"],
            "--stable: -3 is not a positive number",
        ),
        (
            good_csv.clone(),
            vec!["--stable", "50", "--limit", "20"],
            "--stable/--limit",
        ),
    ];
    for (csv, extra, frag) in cases {
        let (cal, reference, readings) = inputs(&f, &csv);
        let mut args = vec![
            "compensate",
            "--calibration",
            &cal,
            "--reference",
            &reference,
            "--readings",
            &readings,
        ];
        args.extend(extra);
        let (code, out, err) = run(&args);
        assert!(code != 0 && code != 101, "{frag}: exit {code}");
        assert!(out.is_empty(), "{frag}: {out}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(frag), "gave: {err}\nwant: {frag}");
    }
    // Bad calibration and reference files, and a missing file.
    let (cal, reference, readings) = inputs(&f, &good_csv);
    let bad_cal = f
        .write("badcal.json", "{ \"rotation\": [[1,0,0],[0,1,0],[0,0,3]] }")
        .display()
        .to_string();
    let bad_ref = f
        .write("badref.json", "{ \"rotation\": [[1,0,0],[0,1,0],[0,0,1]] }")
        .display()
        .to_string();
    let missing = f.dir.join("missing.csv").display().to_string();
    for (c, r, d, frag) in [
        (
            &bad_cal,
            &reference,
            &readings,
            "calibration rotation: not a rotation",
        ),
        (
            &cal,
            &bad_ref,
            &readings,
            "reference: missing key \"inclinometer\"",
        ),
        (&cal, &reference, &missing, "missing.csv"),
    ] {
        let (code, _, err) = run(&[
            "compensate",
            "--calibration",
            c,
            "--reference",
            r,
            "--readings",
            d,
        ]);
        assert!(code != 0 && code != 101);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(frag), "gave: {err}\nwant: {frag}");
    }
}

#[test]
fn bad_rows_are_fault_rows_and_the_stream_goes_on() {
    let (r_ti, r_ht, old) = setup();
    let r20 = tilted(&r_ti, &r_ht, 20.0);
    let (oa, ob) = (format!("{:?}", old.alpha), format!("{:?}", old.beta));
    let (ta, tb) = (format!("{:?}", r20.alpha), format!("{:?}", r20.beta));
    let rows: Vec<(String, &str)> = vec![
        (format!("0.0,{oa},{ob}"), "stable"),
        (format!("0.1,,{ob}"), "fault"),           // empty field
        ("0.2,zero,0".to_string(), "fault"),       // text
        ("0.3,NaN,0".to_string(), "fault"),        // NaN
        ("0.4,0,inf".to_string(), "fault"),        // infinite
        ("0.5,0.5,0".to_string(), "fault"),        // 0.5 rad: beyond the ±10° range
        (format!("0.6,{oa},{ob},1"), "fault"),     // four fields
        (format!("0.7,{oa}"), "fault"),            // two fields
        (format!("0.8,{ta},{tb}"), "compensated"), // the stream went on
        (format!("0.75,{ta},{tb}"), "fault"),      // time backwards
        (format!("0.9,{oa},{ob}"), "stable"),
        (format!("1e9,{oa},{ob}"), "stable"), // a forward glitch of the clock…
        (format!("1.0,{ta},{tb}"), "fault"),  // …one fault row…
        (format!("1.1,{ta},{tb}"), "compensated"), // …then the old time base again
        (format!("1.2,{oa},{ob}"), "stable"),
        (format!("1.3,{ta},{tb}"), "compensated"),
    ];
    let mut csv = String::from("time,alpha,beta\n");
    for (r, _) in &rows {
        csv.push_str(r);
        csv.push('\n');
    }
    let f = Files::new("faults");
    let (cal, reference, readings) = inputs(&f, &csv);
    let (code, out, err) = run(&[
        "compensate",
        "--calibration",
        &cal,
        "--reference",
        &reference,
        "--readings",
        &readings,
        "--filter",
        "none",
        "--stable",
        "10",
        "--limit",
        "100",
    ]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().skip(1).collect();
    assert_eq!(lines.len(), rows.len());
    for ((input, want), line) in rows.iter().zip(&lines) {
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), 11, "{line}");
        assert_eq!(fields[0], input.split(',').next().unwrap(), "{line}");
        assert_eq!(fields[1], *want, "input {input}: {line}");
        if *want == "fault" {
            assert!(fields[2..].iter().all(|x| x.is_empty()), "{line}");
        } else {
            assert!(
                fields[2..].iter().all(|x| x.parse::<f64>().is_ok()),
                "{line}"
            );
        }
    }
    // One line on stderr: how many faults and the first one's reason.
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("9 of 16 readings are faults")
            && err.contains("readings line 3: alpha is empty"),
        "{err}"
    );
}

#[test]
fn a_forward_time_glitch_costs_one_fault_row_with_the_default_filter() {
    let (r_ti, r_ht, old) = setup();
    let r60 = tilted(&r_ti, &r_ht, 60.0);
    let mut csv = String::from("time,alpha,beta\n");
    for k in 0..60 {
        let r = if k < 30 { old } else { r60 };
        let t = if k == 20 {
            "86400000".to_string()
        } else {
            format!("{}", k as f64 * 0.1)
        };
        csv.push_str(&format!("{t},{:?},{:?}\n", r.alpha, r.beta));
    }
    let f = Files::new("glitch");
    let (cal, reference, readings) = inputs(&f, &csv);
    let (code, out, err) = run(&[
        "compensate",
        "--calibration",
        &cal,
        "--reference",
        &reference,
        "--readings",
        &readings,
    ]);
    assert_eq!(code, 0, "{err}");
    let status: Vec<&str> = out
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(status.len(), 60);
    let faults: Vec<usize> = (0..60).filter(|&k| status[k] == "fault").collect();
    assert_eq!(faults, [21], "{status:?}");
    assert!(status[..30].iter().all(|s| *s == "stable" || *s == "fault"));
    // The tilt is seen once the median has three tilted samples, as without a glitch.
    assert_eq!(status[31], "stable");
    assert!(
        status[32..].iter().all(|s| *s == "compensated"),
        "{status:?}"
    );
}

#[test]
fn a_closed_stdout_is_not_a_panic() {
    use std::io::Read;
    use std::process::Stdio;
    let (_, _, old) = setup();
    let mut csv = String::from("time,alpha,beta\n");
    for k in 0..200_000 {
        csv.push_str(&format!(
            "{},{:?},{:?}\n",
            k as f64 * 0.1,
            old.alpha,
            old.beta
        ));
    }
    let f = Files::new("pipe");
    let (cal, reference, readings) = inputs(&f, &csv);
    let mut child = Command::new(env!("CARGO_BIN_EXE_wmps"))
        .args([
            "compensate",
            "--calibration",
            &cal,
            "--reference",
            &reference,
            "--readings",
            &readings,
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut head = [0u8; 100];
    child.stdout.take().unwrap().read_exact(&mut head).unwrap();
    // stdout is closed here (like `| head -c 100`).
    let st = child.wait().unwrap();
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert_ne!(st.code(), Some(101), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(head.starts_with(b"time,status,"));
}

// ---------------------------------------------------------------------------------
// With an accelerometer: REF carries "accelerometer": [ax, ay, az], the CSV has the
// header time,ax,ay,az (g), streamed with fault rows as for the inclinometer.

fn accelerometer_reading(
    r_ti: &Rotation<T, I>,
    r_ht: &Rotation<H, T>,
    arcsec: f64,
) -> wmps::sensors::AccelerometerReading {
    let q = Rotation::<H, H>::rx(arcsec * ARCSEC);
    wmps::sensors::TiltSensorModel::predict(
        &wmps::sensors::Accelerometer::default(),
        &(*r_ti * *r_ht * q),
    )
    .unwrap()
}

fn accelerometer_inputs(f: &Files, csv: &str) -> (String, String, String) {
    let (r_ti, r_ht, _) = setup();
    let old = accelerometer_reading(&r_ti, &r_ht, 0.0);
    let cal = format!("{{ \"rotation\": {} }}", rows(&r_ti));
    let reference = format!(
        "{{ \"rotation\": {}, \"accelerometer\": [{:?}, {:?}, {:?}] }}",
        rows(&r_ht),
        old.ax,
        old.ay,
        old.az
    );
    (
        f.write("cal.json", &cal).display().to_string(),
        f.write("ref.json", &reference).display().to_string(),
        f.write("readings.csv", csv).display().to_string(),
    )
}

#[test]
fn accelerometer_readings_are_compensated_with_fault_rows() {
    use wmps::sensors::{Accelerometer, AccelerometerReading};
    let (r_ti, r_ht, _) = setup();
    let old = accelerometer_reading(&r_ti, &r_ht, 0.0);
    let r20 = accelerometer_reading(&r_ti, &r_ht, 20.0);
    let r500 = accelerometer_reading(&r_ti, &r_ht, 500.0);
    let row = |t: f64, a: &AccelerometerReading| format!("{t},{:?},{:?},{:?}", a.ax, a.ay, a.az);
    let rows_in: Vec<(String, &str)> = vec![
        (row(0.0, &old), "stable"),
        (row(0.1, &r20), "compensated"),
        (row(0.2, &r500), "recalibrate"),
        ("0.3,0,0,1.2".into(), "fault"), // shock
        ("0.4,0,0,0.5".into(), "fault"), // free fall
        ("0.5,2.5,0,0".into(), "fault"), // saturated
        ("0.6,NaN,0,1".into(), "fault"), // NaN
        ("0.7,0,1".into(), "fault"),     // an inclinometer row: three fields
        ("0.8,0,0,1,0".into(), "fault"), // five fields
        ("0.9,0,x,1".into(), "fault"),   // text
        (row(0.15, &r20), "fault"),      // time backwards
        (row(1.0, &r20), "compensated"), // the stream goes on
    ];
    let mut csv = String::from("time,ax,ay,az\n");
    for (r, _) in &rows_in {
        csv.push_str(r);
        csv.push('\n');
    }
    let f = Files::new("accelerometer");
    let (cal, reference, readings) = accelerometer_inputs(&f, &csv);
    let (code, out, err) = run(&[
        "compensate",
        "--calibration",
        &cal,
        "--reference",
        &reference,
        "--readings",
        &readings,
        "--filter",
        "none",
        "--stable",
        "10",
        "--limit",
        "100",
    ]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "time,status,r11,r12,r13,r21,r22,r23,r31,r32,r33");
    assert_eq!(lines.len(), rows_in.len() + 1);
    for (k, (input, want)) in rows_in.iter().enumerate() {
        let l = lines[k + 1];
        assert_eq!(
            l.split(',').nth(1),
            Some(*want),
            "row {k}: {input} gave {l}"
        );
        let time = input.split(',').next().unwrap();
        if *want == "fault" {
            assert_eq!(l, format!("{time},fault,,,,,,,,,"));
        }
    }
    // stderr: how many and the first one's reason (the shock).
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("8 of 12 readings are faults"), "{err}");
    assert!(
        err.contains("readings line 5: accelerometer reading"),
        "{err}"
    );
    assert!(err.contains("shock"), "{err}");
    // The rows are the library's: stable is R_HT,old exactly, compensated eq. 15.
    let parse =
        |l: &str| -> Vec<f64> { l.split(',').skip(2).map(|x| x.parse().unwrap()).collect() };
    let flat = |r: &Rotation<H, T>| -> Vec<f64> {
        let m = *r.matrix();
        (0..3)
            .flat_map(|i| (0..3).map(move |j| m[(i, j)]))
            .collect()
    };
    assert_eq!(parse(lines[1]), flat(&r_ht));
    let reference_state = ReferenceState {
        rotation: r_ht,
        reading: old,
        translation: None,
    };
    let c = Compensator::with_sensor(
        r_ti,
        None,
        reference_state,
        CompensatorOptions::with_sensor(Accelerometer::default()),
    )
    .unwrap();
    let want = c.compensate(&r20).unwrap().rotation;
    assert_eq!(parse(lines[2]), flat(&want));
    // …and that is the tilted stand's tilt to 1e-12 rad.
    let truth = r_ht * Rotation::<H, H>::rx(20.0 * ARCSEC);
    assert!(want.z_image().cross(&truth.z_image()).norm() < 1e-12);
}

#[test]
fn accelerometer_reference_needs_its_header_and_a_valid_reading() {
    let (r_ti, r_ht, _) = setup();
    let old = accelerometer_reading(&r_ti, &r_ht, 0.0);
    let f = Files::new("accelerometer-bad");
    let good = format!("time,ax,ay,az\n0,{:?},{:?},{:?}\n", old.ax, old.ay, old.az);
    let args = |cal: &str, reference: &str, readings: &str| {
        run(&[
            "compensate",
            "--calibration",
            cal,
            "--reference",
            reference,
            "--readings",
            readings,
        ])
    };
    // The inclinometer's header with an accelerometer reference.
    let (cal, reference, readings) = accelerometer_inputs(&f, "time,alpha,beta\n0,0,0\n");
    let (code, out, err) = args(&cal, &reference, &readings);
    assert!(code != 0 && code != 101, "exit {code}");
    assert!(out.is_empty());
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("readings line 1: header is \"time,alpha,beta\", expected \"time,ax,ay,az\""),
        "{err}"
    );
    // The default filter and thresholds run with the accelerometer.
    let (cal, reference, readings) = accelerometer_inputs(&f, &good);
    let (code, out, err) = args(&cal, &reference, &readings);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        out.lines().nth(1).unwrap().split(',').nth(1),
        Some("stable")
    );
    // A reference reading in free fall, and one with both keys.
    for (text, frag) in [
        (
            format!(
                "{{ \"rotation\": {}, \"accelerometer\": [0, 0, 0.5] }}",
                rows(&r_ht)
            ),
            "reference accelerometer: accelerometer reading: |a| = 0.500000 g falls short",
        ),
        (
            format!(
                "{{ \"rotation\": {}, \"accelerometer\": [0, 0, 1], \"inclinometer\": [0, 0] }}",
                rows(&r_ht)
            ),
            "both \"inclinometer\" and \"accelerometer\"",
        ),
    ] {
        let bad = f.write("badref.json", &text).display().to_string();
        let (code, _, err) = args(&cal, &bad, &readings);
        assert!(code != 0 && code != 101, "exit {code}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(frag), "gave: {err}\nwant: {frag}");
    }
}
