//! The cluster path on a real Slurm: starts a private one-node cluster (munged, slurmctld and
//! slurmd on a generated slurm.conf in a temp dir, free ports), submits sharded studies through
//! `deploy/slurm/submit.sh` and checks each merged result byte for byte against the unsharded
//! run, then fails a shard, sees the merge cancelled and recovers with `submit.sh --resume`.
//! Also runs the shell commands of the Kubernetes manifests (no cluster needed). Without Slurm
//! (or python3 with PyYAML) a test skips loudly outside CI and fails in CI (`.ci/setup.sh`).

use std::net::TcpListener;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_active-damping");
/// Longest a submitted study may take to finish (each is a few seconds of simulation; Slurm's
/// scheduling adds a few seconds per job).
const STUDY_TIMEOUT: Duration = Duration::from_secs(240);

/// A small grid (8 runs) and a small Monte Carlo study (8 plants), well under a second each.
/// The grid has no Kbd axis: one would add the simulated-edge scan (≈ 2 s of CPU) to every
/// shard, which tests/study.rs already covers, and the point here is the cluster path.
const GRID: &[&str] = &[
    "--vary",
    "kp1=20:40:4",
    "--vary",
    "kd1=0.6:1.0:2",
    "--duration",
    "2",
    "--motions",
    "cubic@0,0",
];
const MONTE_CARLO: &[&str] = &[
    "--monte-carlo",
    "8",
    "--spread",
    "base_stiffness=0.2,mhat=0.3",
    "--seed",
    "1",
    "--duration",
    "2",
    "--motions",
    "cubic@0,0",
];

fn in_ci() -> bool {
    std::env::var_os("CI").is_some_and(|v| !v.is_empty())
}

/// The daemons and clients the test needs, found on PATH or in the sbin directories.
fn find(program: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/sbin", "/usr/local/sbin"].map(PathBuf::from))
        .map(|d| d.join(program))
        .find(|p| p.is_file())
}

const PROGRAMS: [&str; 8] = [
    "munged",
    "slurmctld",
    "slurmd",
    "sbatch",
    "squeue",
    "scontrol",
    "sinfo",
    "scancel",
];

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A daemon's command: it dies with the test (SIGKILL when the test's thread ends), so a test
/// killed before its Drop guard runs leaves no cluster behind.
fn daemon(program: &Path) -> Command {
    use std::os::unix::process::CommandExt;
    let mut c = Command::new(program);
    // SAFETY: the closure runs in the forked child before exec and only calls prctl, which is
    // async-signal-safe; it touches no memory of the parent.
    unsafe {
        c.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
    c
}

fn text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A running private cluster; dropping it cancels its jobs and stops its daemons (the temp
/// dir is kept, and named, when the test failed).
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    cpus: u32,
    daemons: Vec<(&'static str, Child)>,
}

impl Cluster {
    fn start(programs: &[PathBuf]) -> Cluster {
        let [munged, slurmctld, slurmd, ..] = programs else {
            unreachable!()
        };
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .subsec_nanos();
        let dir = std::env::temp_dir().join(format!("ad-slurm-{}-{nanos}", std::process::id()));
        for sub in ["munge", "state", "spool"] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        let mut cluster = Cluster {
            conf: dir.join("slurm.conf"),
            dir,
            cpus: 0,
            daemons: Vec::new(),
        };
        let d = cluster.dir.clone();

        // munged with its own key and socket, so it never meets a system munged.
        std::fs::set_permissions(d.join("munge"), std::fs::Permissions::from_mode(0o700)).unwrap();
        let key = d.join("munge/munge.key");
        let mut random = vec![0u8; 1024];
        std::io::Read::read_exact(
            &mut std::fs::File::open("/dev/urandom").unwrap(),
            &mut random,
        )
        .unwrap();
        std::fs::write(&key, random).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o400)).unwrap();
        let socket = d.join("munge/munge.socket");
        let child = daemon(munged)
            .arg("--foreground")
            .arg("--force")
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--socket={}", socket.display()))
            .arg(format!(
                "--pid-file={}",
                d.join("munge/munged.pid").display()
            ))
            .arg(format!(
                "--log-file={}",
                d.join("munge/munged.log").display()
            ))
            .arg(format!("--seed-file={}", d.join("munge/seed").display()))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(d.join("munged.err")).unwrap())
            .spawn()
            .expect("munged starts");
        cluster.daemons.push(("munged", child));
        cluster.wait_for("munged's socket", Duration::from_secs(20), |_| {
            socket.exists()
        });

        // The node as slurmd sees this machine (CPUs, sockets, memory), on loopback.
        let probe = Command::new(slurmd).arg("-C").output().expect("slurmd -C");
        let node_line = text(&probe)
            .lines()
            .find(|l| l.starts_with("NodeName="))
            .unwrap_or_else(|| panic!("slurmd -C printed no node: {probe:?}"))
            .to_string();
        let node = node_line["NodeName=".len()..]
            .split_whitespace()
            .next()
            .unwrap()
            .to_string();
        cluster.cpus = node_line
            .split_whitespace()
            .find_map(|f| f.strip_prefix("CPUs="))
            .and_then(|c| c.parse().ok())
            .expect("slurmd -C gives CPUs");
        let user = text(&Command::new("id").arg("-un").output().unwrap())
            .trim()
            .to_string();
        let conf = format!(
            "ClusterName=adtest\n\
             SlurmctldHost={node}(127.0.0.1)\n\
             SlurmctldPort={ctld_port}\n\
             SlurmdPort={d_port}\n\
             SlurmUser={user}\n\
             SlurmdUser={user}\n\
             AuthType=auth/munge\n\
             AuthInfo=socket={socket}\n\
             CredType=cred/munge\n\
             StateSaveLocation={state}\n\
             SlurmdSpoolDir={spool}\n\
             SlurmctldPidFile={d}/slurmctld.pid\n\
             SlurmdPidFile={d}/slurmd.pid\n\
             SlurmctldLogFile={d}/slurmctld.log\n\
             SlurmdLogFile={d}/slurmd.log\n\
             ProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_Core_Memory\n\
             JobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             MpiDefault=none\n\
             SwitchType=switch/none\n\
             ReturnToService=2\n\
             MinJobAge=3600\n\
             SchedulerType=sched/builtin\n\
             {node_line} NodeAddr=127.0.0.1 State=UNKNOWN\n\
             PartitionName=test Nodes={node} Default=YES MaxTime=INFINITE State=UP\n",
            ctld_port = free_port(),
            d_port = free_port(),
            socket = socket.display(),
            state = d.join("state").display(),
            spool = d.join("spool").display(),
            d = d.display(),
        );
        std::fs::write(&cluster.conf, conf).unwrap();
        for (name, program, args) in [
            ("slurmctld", slurmctld, &["-D", "-i"][..]),
            ("slurmd", slurmd, &["-D"][..]),
        ] {
            let child = daemon(program)
                .args(args)
                .env("SLURM_CONF", &cluster.conf)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(std::fs::File::create(d.join(format!("{name}.err"))).unwrap())
                .spawn()
                .unwrap_or_else(|e| panic!("{name} starts: {e}"));
            cluster.daemons.push((name, child));
        }
        cluster.wait_for("the node to be idle", Duration::from_secs(60), |c| {
            text(&c.run("sinfo", &["-h", "-o", "%t"])).trim() == "idle"
        });
        cluster
    }

    /// A Slurm client command talking to this cluster.
    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(find(program).unwrap());
        c.env("SLURM_CONF", &self.conf).stdin(Stdio::null());
        c
    }

    fn run(&self, program: &str, args: &[&str]) -> Output {
        self.command(program).args(args).output().unwrap()
    }

    /// `deploy/slurm/submit.sh ARGS` with `AD_BIN` = `bin`, run from the cluster's dir.
    fn submit(&self, bin: &Path, envs: &[(&str, &str)], args: &[&str]) -> Output {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/slurm/submit.sh");
        let mut c = self.command("bash");
        c.arg(script)
            .args(args)
            .current_dir(&self.dir)
            .env("AD_BIN", bin)
            .env_remove("OUT_DIR")
            .env_remove("AD_CPUS")
            .env_remove("AD_MEM");
        for (k, v) in envs {
            c.env(k, v);
        }
        c.output().unwrap()
    }

    fn wait_for(&self, what: &str, timeout: Duration, mut done: impl FnMut(&Cluster) -> bool) {
        let start = Instant::now();
        while !done(self) {
            assert!(
                start.elapsed() < timeout,
                "timed out after {timeout:?} waiting for {what}; logs in {}",
                self.dir.display()
            );
            std::thread::sleep(Duration::from_millis(250));
        }
    }

    /// Waits until the queue is empty; a job pending for a reason that never clears (asking
    /// for more than the node has) fails at once.
    fn wait_idle(&self) -> Duration {
        let start = Instant::now();
        self.wait_for("the queue to empty", STUDY_TIMEOUT, |c| {
            let queue = text(&c.run("squeue", &["-h", "-o", "%i %T %r"]));
            for bad in [
                "PartitionConfig",
                "BadConstraints",
                "DependencyNeverSatisfied",
            ] {
                assert!(!queue.contains(bad), "a job can never run:\n{queue}");
            }
            queue.trim().is_empty()
        });
        start.elapsed()
    }

    /// One field of `scontrol show job ID` (`JobState`, `NumCPUs`, …).
    fn job_field(&self, id: &str, field: &str) -> String {
        let out = text(&self.run("scontrol", &["show", "job", "-o", id]));
        out.split_whitespace()
            .find_map(|f| f.strip_prefix(&format!("{field}=")))
            .unwrap_or_else(|| panic!("no {field} in: {out}"))
            .to_string()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let user = text(&Command::new("id").arg("-un").output().unwrap());
        if let Some(scancel) = find("scancel") {
            let _ = Command::new(scancel)
                .args(["-u", user.trim()])
                .env("SLURM_CONF", &self.conf)
                .output();
        }
        // slurmd and slurmctld first, munged (which they talk to) last.
        for (_, child) in self.daemons.iter_mut().rev() {
            let _ = child.kill();
            let _ = child.wait();
        }
        if std::thread::panicking() {
            eprintln!(
                "slurm test failed: daemons stopped, logs kept in {}",
                self.dir.display()
            );
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// The study's recorded jobs (`OUT_DIR/jobs`): the array lines `(id, indices)` and the merges.
fn jobs(out_dir: &Path) -> (Vec<(String, String)>, Vec<String>) {
    let text = std::fs::read_to_string(out_dir.join("jobs")).unwrap();
    let (mut arrays, mut merges) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        match f[0] {
            "array" => arrays.push((f[1].to_string(), f[2].to_string())),
            "merge" => merges.push(f[1].to_string()),
            other => panic!("unknown jobs line {other}"),
        }
    }
    (arrays, merges)
}

fn unsharded(args: &[&str]) -> Vec<u8> {
    let out = Command::new(BIN).arg("sweep").args(args).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    out.stdout
}

fn assert_submitted(out: &Output) {
    assert!(
        out.status.success(),
        "submit.sh failed: {}{}",
        text(out),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn assert_result(out_dir: &Path, expected: &[u8], what: &str) {
    let merged = std::fs::read(out_dir.join("study.jsonl"))
        .unwrap_or_else(|e| panic!("{what}: no study.jsonl in {}: {e}", out_dir.display()));
    assert!(
        merged == expected,
        "{what}: the merged result differs from the unsharded run ({} vs {} bytes)",
        merged.len(),
        expected.len()
    );
}

#[test]
fn sharded_studies_on_a_real_slurm_equal_the_unsharded_run_and_a_failed_shard_resumes() {
    let programs: Vec<Option<PathBuf>> = PROGRAMS.iter().map(|p| find(p)).collect();
    let missing: Vec<&str> = PROGRAMS
        .iter()
        .zip(&programs)
        .filter(|(_, p)| p.is_none())
        .map(|(n, _)| *n)
        .collect();
    if !missing.is_empty() {
        let why = format!(
            "Slurm/munge not installed ({} missing; `bash .ci/setup.sh` installs slurm-wlm and munge)",
            missing.join(", ")
        );
        assert!(!in_ci(), "CI is set and {why}");
        eprintln!("SKIPPED tests/slurm.rs: {why}");
        return;
    }
    let programs: Vec<PathBuf> = programs.into_iter().map(Option::unwrap).collect();
    let started = Instant::now();
    let cluster = Cluster::start(&programs);
    eprintln!(
        "slurm: one-node cluster with {} CPUs up in {:.1} s",
        cluster.cpus,
        started.elapsed().as_secs_f64()
    );
    // Every study directory has a space in its path: each one must be quoted all the way.
    let studies = cluster.dir.join("studies with spaces");
    let bin = Path::new(BIN);

    // A 4-shard grid at the default resources: 4 CPUs asked, capped at what the node has.
    let grid_dir = studies.join("grid study");
    let out = cluster.submit(
        bin,
        &[],
        &["--out", grid_dir.to_str().unwrap(), "4"]
            .iter()
            .chain(GRID)
            .copied()
            .collect::<Vec<_>>(),
    );
    assert_submitted(&out);
    let (arrays, merges) = jobs(&grid_dir);
    assert_eq!(arrays.len(), 1);
    assert_eq!(arrays[0].1, "0,1,2,3");
    let cpus = cluster.job_field(&arrays[0].0, "NumCPUs");
    assert_eq!(cpus, cluster.cpus.min(4).to_string(), "CPUs per shard");
    let took = cluster.wait_idle();
    eprintln!(
        "slurm: grid, array of 4 at {cpus} CPUs each on {} CPUs + merge: {:.1} s",
        cluster.cpus,
        took.as_secs_f64()
    );
    assert_eq!(cluster.job_field(&merges[0], "JobState"), "COMPLETED");
    let grid = unsharded(GRID);
    assert_result(&grid_dir, &grid, "grid");

    // A second study into the same directory is refused and leaves the result alone.
    let out = cluster.submit(
        bin,
        &[],
        &["--out", grid_dir.to_str().unwrap(), "4", "--seed", "2"],
    );
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("not empty"));
    assert_result(&grid_dir, &grid, "grid after a refused re-run");

    // A 4-shard Monte Carlo study, resources from a flag (CPUs) and the environment (memory).
    let mc_dir = studies.join("monte carlo");
    let args: Vec<&str> = ["--out", mc_dir.to_str().unwrap(), "--cpus", "1", "4"]
        .iter()
        .chain(MONTE_CARLO)
        .copied()
        .collect();
    let out = cluster.submit(bin, &[("AD_MEM", "300M")], &args);
    assert_submitted(&out);
    let (arrays, _) = jobs(&mc_dir);
    assert_eq!(cluster.job_field(&arrays[0].0, "NumCPUs"), "1");
    assert_eq!(cluster.job_field(&arrays[0].0, "MinMemoryNode"), "300M");
    let took = cluster.wait_idle();
    eprintln!(
        "slurm: Monte Carlo, array of 4 at 1 CPU each on {} CPUs + merge: {:.1} s",
        cluster.cpus,
        took.as_secs_f64()
    );
    let monte_carlo = unsharded(MONTE_CARLO);
    assert_result(&mc_dir, &monte_carlo, "Monte Carlo");

    // Shard 2 fails once: a binary that, for shard 2, waits for a "go" file and then exits 3
    // while a "fail" marker exists. Until "go", the study is certainly still in the queue, so
    // --resume must refuse; after it the merge is cancelled, not left waiting, and --resume
    // re-runs shard 2 alone and merges.
    let marker = studies.join("fail shard 2");
    let go = studies.join("go shard 2");
    std::fs::write(&marker, "").unwrap();
    let flaky = studies.join("flaky binary");
    let quote = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', r"'\''"));
    std::fs::write(
        &flaky,
        format!(
            "#!/bin/sh\n\
             case \" $* \" in *' --shard 2/4 '*)\n\
             \x20 while [ ! -e {go} ]; do sleep 0.2; done\n\
             \x20 if [ -e {m} ]; then rm {m}; echo 'failing shard 2 on purpose' >&2; exit 3; fi;;\n\
             esac\n\
             exec {bin} \"$@\"\n",
            go = quote(&go),
            m = quote(&marker),
            bin = quote(bin),
        ),
    )
    .unwrap();
    std::fs::set_permissions(&flaky, std::fs::Permissions::from_mode(0o755)).unwrap();
    let retry_dir = studies.join("monte carlo retry");
    let args: Vec<&str> = ["--out", retry_dir.to_str().unwrap(), "--cpus", "1", "4"]
        .iter()
        .chain(MONTE_CARLO)
        .copied()
        .collect();
    let out = cluster.submit(&flaky, &[], &args);
    assert_submitted(&out);
    let early = cluster.submit(&flaky, &[], &["--resume", retry_dir.to_str().unwrap()]);
    assert_eq!(early.status.code(), Some(1), "{early:?}");
    assert!(
        String::from_utf8_lossy(&early.stderr).contains("still queued or running"),
        "{early:?}"
    );
    std::fs::write(&go, "").unwrap();
    cluster.wait_idle();
    let (_, merges) = jobs(&retry_dir);
    assert_eq!(merges.len(), 1, "the refused --resume queued nothing");
    assert_eq!(
        cluster.job_field(&merges[0], "JobState"),
        "CANCELLED",
        "the merge after a failed shard"
    );
    assert!(!marker.exists(), "shard 2 ran and failed");
    assert!(!retry_dir.join("shard-2.jsonl").exists());
    assert!(retry_dir.join("shard-3.jsonl").exists());
    assert!(
        !retry_dir.join("study.jsonl").exists(),
        "no result from 3 of 4 shards"
    );

    let resumed = Instant::now();
    let out = cluster.submit(&flaky, &[], &["--resume", retry_dir.to_str().unwrap()]);
    assert_submitted(&out);
    let (arrays, merges) = jobs(&retry_dir);
    assert_eq!(arrays.len(), 2);
    assert_eq!(arrays[1].1, "2", "only the failed shard is re-submitted");
    let took = cluster.wait_idle();
    eprintln!(
        "slurm: --resume of 1 shard + merge: {:.1} s (total test {:.1} s)",
        resumed.elapsed().max(took).as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    assert_eq!(cluster.job_field(&merges[1], "JobState"), "COMPLETED");
    assert_result(&retry_dir, &monte_carlo, "Monte Carlo after --resume");

    // Once complete, --resume has nothing to do.
    let out = cluster.submit(&flaky, &[], &["--resume", retry_dir.to_str().unwrap()]);
    assert_submitted(&out);
    assert!(text(&out).contains("nothing to resume"), "{out:?}");
    assert_eq!(jobs(&retry_dir).1.len(), 2, "no third merge");
}

/// The Kubernetes manifests cannot run here (no cluster), but their shell commands can:
/// tests/slurm/k8s_commands.py runs the Indexed Job's shard command for each index, the merge
/// Job's command and its init container's wait loop (with a stand-in kubectl) from the YAML
/// itself, and checks the unsharded bytes, the removed old result and the wait's exit codes.
#[test]
fn the_kubernetes_manifests_commands_shard_merge_and_wait() {
    let python_yaml = Command::new("python3")
        .args(["-c", "import yaml"])
        .stdin(Stdio::null())
        .output()
        .is_ok_and(|o| o.status.success());
    if !python_yaml {
        let why = "python3 with PyYAML is missing (`bash .ci/setup.sh` installs schemathesis, which brings it)";
        assert!(!in_ci(), "CI is set and {why}");
        eprintln!("SKIPPED the k8s commands test: {why}");
        return;
    }
    let work = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/slurm/k8s_commands.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(BIN)
        .arg(work.path())
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        text(&out),
        String::from_utf8_lossy(&out.stderr)
    );
}
