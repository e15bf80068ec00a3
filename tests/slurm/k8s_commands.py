"""Runs the shell commands of deploy/k8s/*.yaml outside Kubernetes (called by tests/slurm.rs):
the Indexed Job's shard command for every index, the merge Job's command and its init
container's wait loop (with a stand-in kubectl), and checks the merged result is byte for byte
the unsharded run, an old result is removed, and the wait exits 0 on Complete, 1 on Failed.
usage: k8s_commands.py BIN WORKDIR"""
import os
import subprocess
import sys

import yaml

bin_path, work = sys.argv[1], sys.argv[2]
root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "deploy", "k8s")
shards_dir = os.path.join(work, "shards volume")
bindir = os.path.join(work, "bin")
os.makedirs(bindir, exist_ok=True)
os.symlink(bin_path, os.path.join(bindir, "active-damping"))

with open(os.path.join(root, "sweep-job.yaml")) as f:
    sweep = yaml.safe_load(f)
with open(os.path.join(root, "merge-job.yaml")) as f:
    merge = [d for d in yaml.safe_load_all(f) if d["kind"] == "Job"][0]
shard_c = sweep["spec"]["template"]["spec"]["containers"][0]
merge_pod = merge["spec"]["template"]["spec"]
merge_c = merge_pod["containers"][0]
wait_c = merge_pod["initContainers"][0]
assert shard_c["command"] == ["/bin/sh", "-c"] and merge_c["command"] == ["/bin/sh", "-c"]
assert merge_pod["serviceAccountName"] == "ad-merge"
env_of = lambda c: {e["name"]: e["value"] for e in c["env"]}
shards = int(env_of(shard_c)["SHARDS"])
assert sweep["spec"]["completions"] == shards, "completions = SHARDS"
assert env_of(merge_c)["SHARDS"] == str(shards), "the merge's SHARDS = the sweep's"
assert env_of(merge_c)["STUDY"] == env_of(shard_c)["STUDY"], "one STUDY in both"

# The manifests' commands with the volume at a local path (with a space) and a small study.
vol = lambda s: s.replace("/shards", shards_dir)
study = env_of(shard_c)["STUDY"]
flags = ["--monte-carlo", "8", "--spread", "base_stiffness=0.2,mhat=0.3", "--seed", "1",
         "--duration", "2", "--motions", "cubic@0,0"]
env = dict(os.environ, PATH=bindir + os.pathsep + os.environ["PATH"], SHARDS="4", STUDY=study)
out_dir = os.path.join(shards_dir, study)
os.makedirs(out_dir)
with open(os.path.join(out_dir, "study.jsonl"), "w") as f:
    f.write("an old study's result\n")
for i in range(4):
    subprocess.run(["/bin/sh", "-c", vol(shard_c["args"][0]), "sweep-shard", *flags],
                   env=dict(env, JOB_COMPLETION_INDEX=str(i)), check=True)
    assert not os.path.exists(os.path.join(out_dir, "study.jsonl")), "old result removed"
subprocess.run(["/bin/sh", "-c", vol(merge_c["args"][0])], env=env, check=True)
expected = subprocess.run([bin_path, "sweep", *flags], check=True, capture_output=True).stdout
with open(os.path.join(out_dir, "study.jsonl"), "rb") as f:
    assert f.read() == expected, "merged result differs from the unsharded run"
os.remove(os.path.join(out_dir, "shard-1.jsonl"))
r = subprocess.run(["/bin/sh", "-c", vol(merge_c["args"][0])], env=env, capture_output=True)
assert r.returncode != 0, "a merge without shard 1 fails"
assert not os.path.exists(os.path.join(out_dir, "study.jsonl")), "and leaves no result"

# The wait loop: a kubectl that reports no condition twice, then the given ones.
kubectl = os.path.join(bindir, "kubectl")
count = os.path.join(work, "kubectl calls")
with open(kubectl, "w") as f:
    f.write('#!/bin/sh\nn=$(cat "$COUNT" 2>/dev/null || echo 0)\necho $((n + 1)) > "$COUNT"\n'
            '[ "$n" -ge 2 ] && printf %s "$CONDITIONS"\nexit 0\n')
os.chmod(kubectl, 0o755)
wait = wait_c["args"][0].replace("sleep 15", "sleep 0.05")
for conditions, code in [("SuccessCriteriaMet Complete", 0), ("Complete", 0),
                         ("FailureTarget Failed", 1)]:
    if os.path.exists(count):
        os.remove(count)
    r = subprocess.run(["/bin/sh", "-c", wait], env=dict(env, COUNT=count, CONDITIONS=conditions),
                       timeout=30, capture_output=True)
    assert r.returncode == code, (conditions, r)
    with open(count) as f:
        assert f.read().strip() == "3", "waited while the Job had no condition"
print("k8s commands: shards, merge and wait behave")
