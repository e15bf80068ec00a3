"""Drives the server through a client openapi-python-client generated from its document.

Run by tests/python_client.rs: python3 drive.py BASE_URL PARENT_DIR PACKAGE OPENAPI_JSON
(the generated package is PARENT_DIR/PACKAGE). Each step checks typed attributes of the
generated models (never raw JSON); a step that fails is reported and the independent ones
still run, so one run names every gap. Exits 1 if any step failed.
"""

import enum
import importlib
import inspect
import json
import pkgutil
import re
import sys
import time
import traceback

BASE_URL, PARENT, PACKAGE, DOC = sys.argv[1:5]
sys.path.insert(0, PARENT)
pkg = importlib.import_module(PACKAGE)
client_mod = importlib.import_module(f"{PACKAGE}.client")
types_mod = importlib.import_module(f"{PACKAGE}.types")
UNSET = types_mod.UNSET
client = client_mod.Client(base_url=BASE_URL, timeout=30.0, raise_on_unexpected_status=True)


class Gap(Exception):
    """What the generated client cannot do."""


def _template(url):
    return re.sub(r"\{[^}]*\}", "{}", url)


def generated_endpoints():
    """(METHOD, path template) -> the generated module, read from each module's _get_kwargs."""
    found = {}
    api = importlib.import_module(f"{PACKAGE}.api")
    for tag in pkgutil.iter_modules(api.__path__):
        tag_pkg = importlib.import_module(f"{PACKAGE}.api.{tag.name}")
        for op in pkgutil.iter_modules(tag_pkg.__path__):
            mod = importlib.import_module(f"{PACKAGE}.api.{tag.name}.{op.name}")
            src = inspect.getsource(mod._get_kwargs)
            method = re.search(r'"method": "(\w+)"', src).group(1).upper()
            url = re.search(r'"url": f?"([^"]+)"', src).group(1)
            found[(method, _template(url))] = mod
    return found


ENDPOINTS = generated_endpoints()
with open(DOC) as f:
    OPERATION_IDS = {
        (m.upper(), p): op.get("operationId")
        for p, item in json.load(f)["paths"].items()
        for m, op in item.items()
    }


def endpoint(method, path):
    mod = ENDPOINTS.get((method, _template(path)))
    if mod is None:
        raise Gap(
            f"no generated function for {method} {path} (operationId "
            f"{OPERATION_IDS.get((method, path))!r}, shared with another operation?)"
        )
    return mod


def body_type(mod):
    """The generated model class of the endpoint's request body."""
    ann = inspect.signature(mod.sync_detailed).parameters["body"].annotation
    for t in getattr(ann, "__args__", (ann,)):
        if hasattr(t, "from_dict"):
            return t
    raise Gap(f"{mod.__name__}: the request body is not a model ({ann})")


def call(method, path, status=200, body=None, **params):
    """The parsed answer of one call; it must be one of the generated models."""
    mod = endpoint(method, path)
    kwargs = dict(params)
    if body is not None:
        kwargs["body"] = body_type(mod).from_dict(body)
    r = mod.sync_detailed(client=client, **kwargs)
    if r.status_code != status:
        raise Gap(f"{method} {path}: status {r.status_code}, expected {status}: {r.content[:300]!r}")
    parsed = r.parsed
    if parsed is None or not type(parsed).__module__.startswith(f"{PACKAGE}.models"):
        raise Gap(
            f"{method} {path} (operationId {OPERATION_IDS.get((method, path))!r}) parses to "
            f"{parsed!r}: its {status} answer has no response schema"
        )
    return parsed


def attr(model, name):
    """A typed attribute the answer carried (not a key of additional_properties)."""
    if not hasattr(type(model), "__attrs_attrs__") or name not in {
        a.name for a in type(model).__attrs_attrs__
    }:
        extra = sorted(getattr(model, "additional_properties", {}))
        raise Gap(
            f"{type(model).__name__} has no typed attribute {name!r} "
            f"(untyped keys: {extra})"
        )
    value = getattr(model, name)
    if value is UNSET:
        raise Gap(f"{type(model).__name__}.{name} is unset in the answer")
    return value


def path(model, dotted):
    for name in dotted.split("."):
        model = attr(model, name)
    return model


def val(v):
    return v.value if isinstance(v, enum.Enum) else v


def check(cond, what):
    if not cond:
        raise Gap(what)


KBD = 90.0
results = {}
shared = {}


def step(fn):
    started = time.monotonic()
    try:
        fn()
        results[fn.__name__] = None
        print(f"ok   {fn.__name__} ({time.monotonic() - started:.1f} s)", flush=True)
    except Gap as e:
        results[fn.__name__] = str(e)
        print(f"FAIL {fn.__name__}: {e}", flush=True)
    except Exception:  # a generated model that cannot parse the answer, a bug here, ...
        results[fn.__name__] = traceback.format_exc()
        print(f"FAIL {fn.__name__}:\n{traceback.format_exc()}", flush=True)


def gains():
    g = call("GET", "/api/gains")
    check(isinstance(attr(g, "kbd"), float), f"kbd {attr(g, 'kbd')!r} is not a number")
    check(len(attr(g, "kp")) == 2, f"kp {attr(g, 'kp')!r} is not a pair")
    accepted = call("PATCH", "/api/gains", body={"kbd": KBD})
    check(attr(accepted, "kbd") == KBD, f"PATCH answered {accepted!r}")
    check(isinstance(attr(accepted, "seq"), int), f"seq {attr(accepted, 'seq')!r}")
    check(attr(call("GET", "/api/gains"), "kbd") == KBD, "GET after PATCH: kbd not changed")


def limits():
    lim = call("GET", "/api/limits")
    check(attr(lim, "dt") == 0.002, f"dt {attr(lim, 'dt')!r}")
    check(path(lim, "defaults.kbd") >= 0, "defaults.kbd")
    check(attr(lim, "settled_hold_s") > 0, "settled_hold_s")


def motion():
    started = call("POST", "/api/motion", body={"trajectory": "cubic"})
    check(val(attr(started, "motion")) == "cubic", f"motion {attr(started, 'motion')!r}")
    check(isinstance(attr(started, "start_seq"), int), f"start_seq {attr(started, 'start_seq')!r}")


def state():
    s = call("GET", "/api/state")
    check(attr(s, "paused") is False, "paused")
    check(isinstance(attr(s, "seq"), int), f"seq {attr(s, 'seq')!r}")
    check(isinstance(attr(s, "t"), float), f"t {attr(s, 't')!r} is not a number")
    check(len(attr(s, "q")) == 2, f"q {attr(s, 'q')!r} is not a pair")


def metrics():
    """Waits for the live loop to settle after the motion (typed status), at most 40 s."""
    deadline = time.monotonic() + 40
    while True:
        m = call("GET", "/api/metrics")
        status = val(path(m, "live.status"))
        # The first reports after the POST may still be the previous run's.
        if val(attr(m, "motion")) == "cubic" and status == "settled":
            break
        check(time.monotonic() < deadline, f"live status still {status!r} after 40 s")
        time.sleep(0.25)
    live = path(m, "live.settling_time_s")
    twin_status = val(path(m, "twin.status"))
    check(isinstance(live, float) and live > 0, f"live settling time {live!r}")
    check(twin_status in ("running", "settled", "not_settled", "diverged"), twin_status)
    shared["live_settling_s"] = live


def runs():
    # A reset ends the live run (unless both loops already ended it); the notebook stores it.
    # The body `{}`: 0.29.1 sends an omitted optional JSON body as `json=UNSET` and fails
    # (openapi-python-client issue #1425), so the client has to pass one.
    call("POST", "/api/reset", body={})
    deadline = time.monotonic() + 10
    while True:
        listed = call("GET", "/api/runs")
        if attr(listed, "total") >= 1:
            break
        check(time.monotonic() < deadline, "no run recorded 10 s after the reset")
        time.sleep(0.2)
    first = attr(listed, "runs")[0]
    run_id = attr(first, "id")
    one = call("GET", "/api/runs/{id}", id=run_id)
    check(attr(one, "id") == run_id, f"GET /api/runs/{run_id} is run {attr(one, 'id')}")
    check(val(attr(one, "motion")) == "cubic", f"motion {attr(one, 'motion')!r}")
    check(path(one, "settings.kbd") == KBD, f"recorded kbd {path(one, 'settings.kbd')!r}")
    live = path(one, "live.settling_time_s")
    if "live_settling_s" in shared:
        check(abs(live - shared["live_settling_s"]) < 0.05, f"recorded live settling {live}")


def sweep():
    # one motion (the default set is the dashboard's three: 3 points × 3 runs)
    body = {"vary": [{"param": "kbd", "from": 20, "to": 80, "steps": 3}], "duration": 3, "trajectory": "cubic"}
    created = call("POST", "/api/sweeps", status=202, body=body)
    check(val(attr(created, "kind")) == "grid", f"kind {attr(created, 'kind')!r}")
    check(attr(created, "total") == 3, f"total {attr(created, 'total')}")
    job_id = attr(created, "id")
    deadline = time.monotonic() + 30
    while True:
        job = call("GET", "/api/sweeps/{id}", id=job_id)
        status = val(attr(job, "status"))
        if status in ("done", "cancelled", "failed"):
            break
        check(time.monotonic() < deadline, f"job {job_id} still {status} after 30 s")
        time.sleep(0.2)
    check(status == "done", f"job {job_id} ended {status}: {attr(job, 'error')!r}")
    check(path(job, "progress.done") == 3, f"progress {attr(job, 'progress')!r}")
    rows = attr(job, "results")
    check(len(rows) == 3, f"{len(rows)} results")
    for i, (row, kbd) in enumerate(zip(rows, [20.0, 50.0, 80.0])):
        check(attr(row, "index") == i, f"result {i}: index {attr(row, 'index')}")
        check(attr(row, "vary")["kbd"] == kbd, f"result {i}: vary {attr(row, 'vary')!r}")
        check(val(attr(row, "status")) in ("settled", "not_settled", "diverged"), "status")
        check(attr(row, "samples") > 0, f"result {i}: samples {attr(row, 'samples')}")
    jobs = attr(call("GET", "/api/sweeps"), "jobs")
    check(job_id in [attr(j, "id") for j in jobs], f"job {job_id} not in the list")


for s in [gains, limits, motion, state, metrics, runs, sweep]:
    step(s)

failed = {k: v for k, v in results.items() if v is not None}
print(f"{len(results) - len(failed)}/{len(results)} steps passed", flush=True)
sys.exit(1 if failed else 0)
