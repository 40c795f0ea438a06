//! `mpcrl drive` against the TurtleBot3 stand-in (`scripts/turtlebot3_standin.py`, Cyclone DDS,
//! written apart from the Rust code) on loopback unicast only: every process runs with
//! `ROS_LOCALHOST_ONLY=1` and `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, the stand-in with a
//! `CYCLONEDDS_URI` of multicast off, interface and peer 127.0.0.1. Each test has its own DDS
//! domain and a bounded time.
//!
//! The stand-in needs Python with `cyclonedds`: `MPCRL_DDS_PYTHON`, else `target/dds-venv`. Without
//! it the tests skip with a message, except under CI (or `MPCRL_REQUIRE_DDS=1`), where they fail.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const LOOPBACK_URI: &str = "<CycloneDDS><Domain Id='any'><General><Interfaces><NetworkInterface address='127.0.0.1'/></Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>30</MaxAutoParticipantIndex><Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A Python that imports cyclonedds, or `None` (with a message) when absent and not required.
fn python() -> Option<PathBuf> {
    let candidates: Vec<PathBuf> = std::env::var_os("MPCRL_DDS_PYTHON")
        .map(PathBuf::from)
        .into_iter()
        .chain(std::iter::once(root().join("target/dds-venv/bin/python")))
        .collect();
    for p in candidates {
        let ok = Command::new(&p)
            .args(["-c", "import cyclonedds"])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return Some(p);
        }
    }
    let required = common::ci() || std::env::var("MPCRL_REQUIRE_DDS").is_ok_and(|v| v == "1");
    assert!(
        !required,
        "no Python with cyclonedds (CI and MPCRL_REQUIRE_DDS=1 require it): set MPCRL_DDS_PYTHON"
    );
    eprintln!("skipping: no Python with cyclonedds (set MPCRL_DDS_PYTHON, or python3 -m venv target/dds-venv && target/dds-venv/bin/pip install cyclonedds)");
    None
}

fn loopback(c: &mut Command, domain: u16) -> &mut Command {
    c.env("ROS_LOCALHOST_ONLY", "1")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("CYCLONEDDS_URI", LOOPBACK_URI)
}

/// The stand-in killed on drop (every test's bound).
struct StandIn(Child);

impl Drop for StandIn {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn standin(py: &Path, domain: u16, log: &Path, args: &[&str]) -> StandIn {
    let child = loopback(&mut Command::new(py), domain)
        .arg(root().join("scripts/turtlebot3_standin.py"))
        .args(["--log", log.to_str().unwrap(), "--duration", "60"])
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    StandIn(child)
}

fn drive(domain: u16, out: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mpcrl"));
    loopback(&mut c, domain)
        .args(["drive", "--out", out.to_str().unwrap()])
        .args([
            "--controller",
            "mpc",
            "--backend",
            "sqp",
            "--horizon",
            "1.2",
        ])
        .args(args);
    c
}

/// Waits for `child` at most `limit`; kills it past that (and fails).
fn wait_bounded(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn stderr_of(child: &mut Child) -> String {
    use std::io::Read;
    let mut s = String::new();
    if let Some(e) = child.stderr.as_mut() {
        let _ = e.read_to_string(&mut s);
    }
    s
}

fn log_lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// The UDP sockets of process `pid`: (local address, remote address) as /proc/net/udp{,6} give
/// them (hex).
fn udp_sockets(pid: u32) -> Vec<(String, String)> {
    let inodes: Vec<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|d| {
            d.filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
                .filter_map(|l| {
                    let s = l.to_string_lossy().to_string();
                    s.strip_prefix("socket:[")
                        .and_then(|r| r.strip_suffix(']'))
                        .map(str::to_string)
                })
                .collect()
        })
        .unwrap_or_default();
    let mut out = Vec::new();
    for table in ["/proc/net/udp", "/proc/net/udp6"] {
        for line in std::fs::read_to_string(table)
            .unwrap_or_default()
            .lines()
            .skip(1)
        {
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() > 9 && inodes.iter().any(|i| i == f[9]) {
                out.push((f[1].to_string(), f[2].to_string()));
            }
        }
    }
    out
}

/// `mpcrl dataset inspect --json` of a drive's bag (the dataset reader, not the drive's own code).
fn inspect_bag(bag: &Path) -> serde_json::Value {
    let inspect = common::mpcrl(&["dataset", "inspect", bag.to_str().unwrap(), "--json"]);
    assert!(
        inspect.status.success(),
        "{}",
        String::from_utf8_lossy(&inspect.stderr)
    );
    serde_json::from_slice(&inspect.stdout).unwrap()
}

/// `mpcrl episode` on the model plant with the drive's settings `flags`, its report set in
/// `out`; its JSON.
fn model_episode(out: &Path, flags: &[&str]) -> serde_json::Value {
    let args = [
        &["episode", "--json", "--out", out.to_str().unwrap()][..],
        &[
            "--controller",
            "mpc",
            "--backend",
            "sqp",
            "--horizon",
            "1.2",
        ][..],
        flags,
    ]
    .concat();
    let model = common::mpcrl(&args);
    assert!(
        model.status.success(),
        "{}",
        String::from_utf8_lossy(&model.stderr)
    );
    serde_json::from_slice(&model.stdout).unwrap()
}

/// `mpcrl report compare MODEL LIVE --fail-on-regression` succeeds and lists the one group.
fn compare_with_model(model: &Path, live: &Path) {
    let cmp = common::mpcrl(&[
        "report",
        "compare",
        model.to_str().unwrap(),
        live.to_str().unwrap(),
        "--fail-on-regression",
    ]);
    let text = String::from_utf8_lossy(&cmp.stdout);
    assert!(
        cmp.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&cmp.stderr)
    );
    assert!(text.contains("| 1200 ms | mpc | none | sqp |"), "{text}");
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// From (−1, −1, 0) the stand-in (actuator lag 0.05 s) is driven to within 0.15 m of the goal (a
/// tenth of the start's distance; the last centimetres, where MPC creeps, vary with the odometry's
/// timing: 0.04–0.12 m in runs here) by MPC (sqp, N = 12, 1.2 s, 20 s); the drive's accumulated cost is within 10 % of `mpcrl episode`'s on the model plant
/// with the same lag. Not closer: the live loop sees odometry at 30 Hz (up to 33 ms old at a step)
/// and its steps start on the machine's scheduler, where the model plant is observed exactly at
/// each step (measured here: 0.5 % apart alone, 5.7 % with this file's other tests beside it on
/// two cores, before the stand-in caught up with the wall clock). The drive's sockets are bound to 127.0.0.1 or the wildcard and talk to no other
/// address, no multicast group is joined while it runs, and its bag reads back through
/// `mpcrl dataset` with the messages counted.
#[test]
fn drive_stabilises_the_standin_like_the_model_plant() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let domain = 61;
    let log = dir.path().join("standin.jsonl");
    let _s = standin(&py, domain, &log, &["--start", "-1,-1,0", "--lag", "0.05"]);
    let out = dir.path().join("drive");
    let flags = [
        "--dt",
        "0.1",
        "--start",
        "-1,-1,0",
        "--duration",
        "20",
        "--actuator-lag",
        "0.05",
    ];
    let igmp_before = std::fs::read_to_string("/proc/net/igmp").unwrap_or_default();
    let mut child = drive(domain, &out, &flags)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // the sockets, once the drive is under way
    std::thread::sleep(Duration::from_secs(4));
    let socks = udp_sockets(child.id());
    let igmp_during = std::fs::read_to_string("/proc/net/igmp").unwrap_or_default();
    let status = wait_bounded(&mut child, Duration::from_secs(60));
    let err = stderr_of(&mut child);
    assert!(status.success(), "drive failed: {err}");
    assert!(!socks.is_empty(), "no UDP socket seen for the drive");
    for (local, remote) in &socks {
        let host = local.split(':').next().unwrap();
        // 0100007F is 127.0.0.1, 00000000 the wildcard (IPv6: the same as 32 hex digits)
        let ok_local = host == "0100007F" || host.chars().all(|c| c == '0');
        let rhost = remote.split(':').next().unwrap();
        let ok_remote = rhost == "0100007F" || rhost.chars().all(|c| c == '0');
        assert!(
            ok_local && ok_remote,
            "a socket off loopback: {local} -> {remote}"
        );
    }
    // 239.255.0.1 (DDS discovery's group) is 0100FFEF in /proc/net/igmp's little-endian hex
    let joined = |s: &str| s.to_ascii_uppercase().contains("0100FFEF");
    assert!(
        !joined(&igmp_during) || joined(&igmp_before),
        "the DDS multicast group was joined while the drive ran:\n{igmp_during}"
    );
    let res: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("drive.json")).unwrap()).unwrap();
    let ep = &res["episode"];
    let dist = ep["final_distance"].as_f64().unwrap();
    // the model plant with the same settings, into a report set of its own
    let model_dir = dir.path().join("model");
    let model = model_episode(&model_dir, &flags);
    let m = model;
    let (live, sim) = (
        ep["accumulated_cost"].as_f64().unwrap(),
        m["accumulated_cost"].as_f64().unwrap(),
    );
    let sim_dist = m["final_distance"].as_f64().unwrap();
    eprintln!("live: cost {live}, final distance {dist} m; model plant: cost {sim}, final distance {sim_dist} m");
    assert!(
        dist < 0.15,
        "the stand-in did not reach the goal: {dist} m from it"
    );
    assert!(
        (live - sim).abs() <= 0.10 * sim,
        "live cost {live} against the model plant's {sim}"
    );
    let d = &res["drive"];
    assert!(d["odometry_received"].as_u64().unwrap() > 200);
    // the drive's report set reads like an episode's, with the live link and timings, and
    // compares with the model plant's
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["live"]["odometry_received"], d["odometry_received"]);
    assert_eq!(
        report["groups"][0]["accumulated_cost"]["mean"],
        ep["accumulated_cost"]
    );
    let summary = common::mpcrl(&["report", "summarize", out.to_str().unwrap()]);
    assert!(summary.status.success());
    let text = String::from_utf8_lossy(&summary.stdout);
    assert!(
        text.contains("| 1.2 s (N=12) | mpc | none | sqp |") && text.contains("On the robot"),
        "{text}"
    );
    compare_with_model(&model_dir, &out);
    // the bag: every message the drive logged, read back by the dataset reader
    let i = inspect_bag(&out.join("bag.mcap"));
    let samples = i["samples"].as_u64().unwrap_or(0);
    assert_eq!(
        samples,
        d["odometry_received"].as_u64().unwrap(),
        "bag odometry samples: {i}"
    );
    // the live bag through the dataset tools: the prediction error and the identification read
    // its odometry and its commands
    let bag = out.join("bag.mcap");
    for (tool, file) in [("predict", "predict.json"), ("identify", "identify.json")] {
        let o = dir.path().join(tool);
        let r = common::mpcrl(&[
            "dataset",
            tool,
            "--out",
            o.to_str().unwrap(),
            bag.to_str().unwrap(),
        ]);
        assert!(
            r.status.success(),
            "dataset {tool}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(o.join(file)).unwrap()).unwrap();
        let rec = &j["recordings"][0];
        assert_eq!(
            rec["samples"], d["odometry_received"],
            "dataset {tool}: {rec}"
        );
    }
    let id: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("identify/identify.json")).unwrap(),
    )
    .unwrap();
    // one row for the group, one for the recording: the bag's commands were fitted
    assert_eq!(
        id["rows"].as_array().map(Vec::len),
        Some(2),
        "{}",
        id["rows"]
    );
}

/// From the paper protocol's four starts (2.8 m from the goal, headings 0, π/2, −π/2, π; 1.2 s,
/// lag 0.05 s, no noise), driven at once on four domains for 30 s: MPC brings the stand-in
/// within 0.10 m of the goal from each (the model plant ends 0.034–0.047 m away and stays within
/// the harness's 0.05 m after 16–27 s; the live runs of scripts/drive_standin.sh end within
/// 0.073 m at 20 s), and each drive's cost is within 5 % of the model plant's from that start
/// (0.1–0.4 % in that script's runs, one at a time; four at once on two cores start their steps
/// later), with no new failure in `report compare`.
#[test]
fn drive_stabilises_the_standin_from_the_papers_four_starts() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let starts = [
        "-2,-2,0",
        "2,-2,1.5707963267948966",
        "-2,2,-1.5707963267948966",
        "2,2,3.141592653589793",
    ];
    let mut runs = Vec::new();
    for (i, start) in starts.iter().enumerate() {
        let domain = 66 + i as u16;
        let log = dir.path().join(format!("standin{i}.jsonl"));
        let st = format!("--start={start}");
        let s = standin(&py, domain, &log, &[&st, "--lag", "0.05"]);
        let out = dir.path().join(format!("drive{i}"));
        let flags = [
            "--dt".to_string(),
            "0.1".into(),
            st.clone(),
            "--duration".into(),
            "30".into(),
            "--actuator-lag".into(),
            "0.05".into(),
        ];
        let f: Vec<&str> = flags.iter().map(String::as_str).collect();
        let child = drive(domain, &out, &f)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        runs.push((s, child, out, flags));
    }
    for (i, (_s, mut child, out, flags)) in runs.into_iter().enumerate() {
        let status = wait_bounded(&mut child, Duration::from_secs(90));
        let err = stderr_of(&mut child);
        assert!(status.success(), "drive from {} failed: {err}", starts[i]);
        let res: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("drive.json")).unwrap())
                .unwrap();
        let f: Vec<&str> = flags.iter().map(String::as_str).collect();
        let model_dir = dir.path().join(format!("model{i}"));
        let m = model_episode(&model_dir, &f);
        let ep = &res["episode"];
        let (dist, live, sim) = (
            ep["final_distance"].as_f64().unwrap(),
            ep["accumulated_cost"].as_f64().unwrap(),
            m["accumulated_cost"].as_f64().unwrap(),
        );
        eprintln!(
            "from {}: live cost {live}, final distance {dist} m; model cost {sim}, final distance {} m",
            starts[i], m["final_distance"]
        );
        assert!(dist < 0.10, "from {}: {dist} m from the goal", starts[i]);
        assert!(
            (live - sim).abs() <= 0.05 * sim,
            "from {}: live cost {live} against the model plant's {sim}",
            starts[i]
        );
        compare_with_model(&model_dir, &out);
    }
}

/// SIGINT while the robot moves: the stand-in receives a zero command within 100 ms, and the
/// drive exits with 128 + 2.
#[test]
fn sigint_stops_the_robot_within_100_ms() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let domain = 62;
    let log = dir.path().join("standin.jsonl");
    let _s = standin(&py, domain, &log, &["--start", "-2,-2,0"]);
    let out = dir.path().join("drive");
    let mut child = drive(domain, &out, &["--start", "-2,-2,0", "--duration", "30"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // wait until the robot is moving
    let t0 = Instant::now();
    loop {
        let moving = log_lines(&log)
            .iter()
            .any(|e| e["kind"] == "cmd" && e["v"].as_f64().is_some_and(|v| v.abs() > 0.05));
        if moving {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the robot never moved"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let at = unix_now();
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = wait_bounded(&mut child, Duration::from_secs(10));
    assert_eq!(status.code(), Some(130), "{}", stderr_of(&mut child));
    std::thread::sleep(Duration::from_millis(300));
    let zero = log_lines(&log)
        .into_iter()
        .filter(|e| e["kind"] == "cmd" && e["wall"].as_f64().unwrap() >= at)
        .find(|e| e["v"] == 0.0 && e["w"] == 0.0)
        .expect("no zero command after SIGINT");
    let after = zero["wall"].as_f64().unwrap() - at;
    assert!(
        after <= 0.1,
        "the zero command came {after:.3} s after SIGINT"
    );
}

/// The stand-in stops publishing odometry: the drive stops the robot and fails, naming the
/// topic and the age.
#[test]
fn stale_odometry_stops_the_robot() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let domain = 63;
    let log = dir.path().join("standin.jsonl");
    let _s = standin(&py, domain, &log, &["--silent-after", "4"]);
    let out = dir.path().join("drive");
    let mut child = drive(domain, &out, &["--duration", "30", "--stale", "0.5"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = wait_bounded(&mut child, Duration::from_secs(30));
    let err = stderr_of(&mut child);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("odometry on /odom is") && err.contains("limit 0.5 s"),
        "{err}"
    );
    std::thread::sleep(Duration::from_millis(300));
    let last = log_lines(&log)
        .into_iter()
        .rfind(|e| e["kind"] == "cmd")
        .expect("no command reached the stand-in");
    assert!(last["v"] == 0.0 && last["w"] == 0.0, "last command {last}");
}

/// A plain Twist towards a TwistStamped robot is an error naming both types, not a silent loss,
/// and `--cmd-type twist-stamped` drives it (its bag readable with the commands); with no robot
/// at all the error names the domain and the topic.
#[test]
fn a_type_mismatch_and_a_missing_robot_are_errors() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let domain = 64;
    let log = dir.path().join("standin.jsonl");
    let s = standin(&py, domain, &log, &["--cmd-type", "twist-stamped"]);
    let out = dir.path().join("drive");
    let run = |domain: u16, extra: &[&str]| {
        let mut c = drive(domain, &out, &[&["--duration", "5"][..], extra].concat())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let status = wait_bounded(&mut c, Duration::from_secs(30));
        (status, stderr_of(&mut c))
    };
    let (status, err) = run(domain, &[]);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("type mismatch on /cmd_vel")
            && err.contains("geometry_msgs/msg/TwistStamped")
            && err.contains("--cmd-type twist-stamped"),
        "{err}"
    );
    // the stamped command reaches it, and the bag keeps the commands as sent (stamped)
    let (status, err) = run(domain, &["--cmd-type", "twist-stamped"]);
    assert!(status.success(), "{err}");
    let got = log_lines(&log)
        .iter()
        .filter(|e| e["kind"] == "cmd")
        .count();
    assert!(got >= 40, "{got} stamped commands reached the stand-in");
    let i = inspect_bag(&out.join("bag.mcap"));
    assert_eq!(i["fields"]["cmd"], true, "{i}");
    drop(s);
    let (status, err) = run(65, &["--start-timeout", "1"]);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("no odometry on /odom") && err.contains("domain 65"),
        "{err}"
    );
}
