import json, shutil, subprocess, time, urllib.request, os, tempfile, statistics, sys
# Seeds a fresh server through its API and times the dashboards. Usage:
#   python3 tests/e2e/dashboard_perf.py [SETS]   (CAPGRASP_BIN picks the binary)
BIN = os.environ.get("CAPGRASP_BIN", os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../target/debug/capgrasp"))
data = tempfile.mkdtemp()
env = dict(os.environ, CAPGRASP_ADMIN_PASSWORD="perf-password-123", CAPGRASP_ADMIN_TOKEN="perf-token-0123456789abcdef")
p = subprocess.Popen([BIN, "serve", "--bind", "127.0.0.1:18931", "--data-dir", data, "--workers", "0"], env=env,
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
base = "http://127.0.0.1:18931"
H = {"Authorization": "Bearer perf-token-0123456789abcdef", "Content-Type": "application/json"}
def call(method, path, body=None):
    r = urllib.request.Request(base + path, data=json.dumps(body).encode() if body is not None else None, headers=H, method=method)
    with urllib.request.urlopen(r) as f:
        return f.status, f.read()
for _ in range(100):
    try:
        call("GET", "/api/v1/health"); break
    except Exception:
        time.sleep(0.2)
try:
    projects = json.loads(call("GET", "/api/v1/projects")[1])["items"]
    pid = [x for x in projects if x["name"] == "Demo"][0]["id"]
    obj = json.loads(call("GET", f"/api/v1/objects?project_id={pid}")[1])["items"][0]["id"]
    N = int(sys.argv[1]) if len(sys.argv) > 1 else 500
    t0 = time.time()
    methods = ["capgrasp-cr", "capgrasp-nr", "antipodal", "graspnet-filter", "gonet-discrete"]
    cons = []
    for a in (30, 45, 60, 75, 90):
        c = json.loads(call("POST", "/api/v1/constraints", {"object_id": obj, "axis": [0, 0, -1], "half_angle_deg": a})[1])
        cons.append(c["id"])
    for i in range(N):
        grasps = [{"q": [0, 1, 0, 0] if k % 3 else [1, 0, 0, 0], "p": [0, 0, 0.2], "score": k / 50, "sim_outcome": {"success": k % 2 == 0}} for k in range(50)]
        call("POST", "/api/v1/grasp-sets", {"object_id": obj, "constraint_id": cons[i % 5], "method": methods[i % 5], "grasps": grasps})
    for i in range(100):
        metrics = [{"method": m, "alpha_deg": a, "auc": 0.3, "kept_ratio": 0.9, "success_rate": 0.5, "grasps": 6400,
                    "curve": [[j / 100, 1 - j / 200] for j in range(101)]} for m in methods for a in (30, 45, 60, 75, 90)]
        results = [{"object": f"obj{o}", "method": m, "alpha_deg": a, "sector": s, "grasps": 200, "kept": 180, "successes": 90}
                   for o in range(20) for m in methods for a in (30, 45, 60, 75, 90) for s in range(4)]
        call("POST", "/dash/benchmark-runs", {"project_id": pid, "name": f"run {i}", "metrics": metrics, "results": results})
    print(f"seeded {N} grasp sets x 50 grasps and 100 benchmark runs x 2000 result rows in {time.time()-t0:.1f} s")
    for path in ["/dash/runs", f"/dash/runs?project={pid}&limit=100", f"/dash/review?project={pid}&state=unreviewed",
                 f"/dash/methods?source=sets&project={pid}", "/dash/methods", "/dash/methods/table.csv?source=sets",
                 f"/dash/activity?project={pid}", "/dash/runs/sets.csv"]:
        times = []
        for _ in range(10):
            t = time.time(); st, body = call("GET", path); times.append((time.time() - t) * 1000)
            assert st == 200
        times.sort()
        print(f"{path:55s} median {statistics.median(times):7.1f} ms  max {times[-1]:7.1f} ms  ({len(body)//1024} KiB)")
finally:
    p.terminate(); p.wait()
    shutil.rmtree(data, ignore_errors=True)
