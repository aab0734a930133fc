#!/usr/bin/env python3
"""A small capgrasp REST client using only the Python standard library.

It uploads a scan, enqueues a job on it (by default: sample 200 grasps with
CAPGrasp-CR in a 30-degree top-down cone), follows the job's Server-Sent Events
until it finishes, and downloads the results (the grasp set as JSON and CSV when
the job produced one, and the object's viewer cloud).

    export CAPGRASP_URL=http://127.0.0.1:8080 CAPGRASP_TOKEN=...   # capgrasp token create --user me
    python3 examples/capgrasp_client.py mug.obj --scale 0.001 --out results/

Run with --help for the options. Exit code 0 when the job succeeded, 1 otherwise,
2 for bad arguments; errors print the server's problem document.
"""

import argparse
import json
import mimetypes
import os
import sys
import urllib.error
import urllib.request
import uuid


class ApiError(Exception):
    """A failed request, with the server's problem+json document when it sent one."""

    def __init__(self, status, problem):
        self.status = status
        self.problem = problem
        title = problem.get("title", "request failed")
        detail = problem.get("detail", "")
        super().__init__(f"HTTP {status}: {title}" + (f": {detail}" if detail else ""))


class Client:
    def __init__(self, base_url, token, timeout=60):
        self.base = base_url.rstrip("/") + "/api/v1"
        self.token = token
        self.timeout = timeout

    def _request(self, method, path, body=None, content_type=None, headers=None, stream=False):
        req = urllib.request.Request(self.base + path, data=body, method=method)
        req.add_header("Authorization", f"Bearer {self.token}")
        if content_type:
            req.add_header("Content-Type", content_type)
        if method == "POST":
            # Safe to retry: the server replays the first response for the same key.
            req.add_header("Idempotency-Key", str(uuid.uuid4()))
        for k, v in (headers or {}).items():
            req.add_header(k, v)
        try:
            res = urllib.request.urlopen(req, timeout=self.timeout)
        except urllib.error.HTTPError as e:
            raw = e.read()
            try:
                problem = json.loads(raw)
            except ValueError:
                problem = {"title": raw.decode("utf-8", "replace")[:300]}
            raise ApiError(e.code, problem) from None
        if stream:
            return res
        with res:
            return res.read()

    def json(self, method, path, payload=None):
        body = None if payload is None else json.dumps(payload).encode()
        raw = self._request(method, path, body, "application/json" if body else None)
        return json.loads(raw) if raw else None

    def upload(self, path, name=None, scale=None, project=None):
        """POST /objects as multipart/form-data (field `file`)."""
        boundary = uuid.uuid4().hex
        fields = {}
        if name:
            fields["name"] = name
        if scale is not None:
            fields["scale"] = str(scale)
        if project is not None:
            fields["project"] = str(project)
        parts = []
        for k, v in fields.items():
            parts.append(
                f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode()
            )
        filename = os.path.basename(path)
        ctype = mimetypes.guess_type(filename)[0] or "application/octet-stream"
        with open(path, "rb") as f:
            data = f.read()
        parts.append(
            (
                f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{filename}"\r\n'
                f"Content-Type: {ctype}\r\n\r\n"
            ).encode()
            + data
            + b"\r\n"
        )
        parts.append(f"--{boundary}--\r\n".encode())
        raw = self._request(
            "POST", "/objects", b"".join(parts), f"multipart/form-data; boundary={boundary}"
        )
        return json.loads(raw)

    def events(self, job_id, last_event_id=None):
        """Yield (id, event, data) from GET /jobs/{id}/events until the stream ends."""
        headers = {"Accept": "text/event-stream"}
        if last_event_id:
            headers["Last-Event-ID"] = str(last_event_id)
        res = self._request("GET", f"/jobs/{job_id}/events", headers=headers, stream=True)
        event_id, event, data = None, "message", []
        with res:
            for raw in res:
                line = raw.decode("utf-8").rstrip("\r\n")
                if not line:
                    if data:
                        yield event_id, event, json.loads("\n".join(data))
                    event, data = "message", []
                    continue
                if line.startswith(":"):
                    continue  # keep-alive comment
                field, _, value = line.partition(":")
                value = value[1:] if value.startswith(" ") else value
                if field == "id":
                    event_id = value
                elif field == "event":
                    event = value
                elif field == "data":
                    data.append(value)

    def wait(self, job_id, on_event=None):
        """Follow a job's events to its end, resuming after dropped connections."""
        last = None
        while True:
            try:
                for event_id, event, data in self.events(job_id, last):
                    last = event_id
                    if on_event:
                        on_event(event, data)
            except (OSError, urllib.error.URLError):
                pass  # connection dropped: resume from the last event
            job = self.json("GET", f"/jobs/{job_id}")
            if job["status"] in ("succeeded", "failed", "cancelled", "dead"):
                return job

    def download(self, path, dest):
        with open(dest, "wb") as f:
            f.write(self._request("GET", path))
        return dest


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scan", help="scan file to upload (PLY, PCD, OBJ, STL, XYZ)")
    p.add_argument("--url", default=os.environ.get("CAPGRASP_URL", "http://127.0.0.1:8080"))
    p.add_argument("--token", default=os.environ.get("CAPGRASP_TOKEN"))
    p.add_argument("--scale", type=float, help="metres per file unit")
    p.add_argument("--project", help="project id or name")
    p.add_argument("--kind", default="sample", help="job kind (default: sample)")
    p.add_argument(
        "--payload",
        default='{"method": "capgrasp-cr", "n": 200, '
        '"constraint": {"axis": [0, 0, -1], "half_angle_deg": 30}}',
        help="JSON payload fields of the job; object_id is added",
    )
    p.add_argument(
        "--no-object", action="store_true", help="do not add object_id to the job's payload"
    )
    p.add_argument("--out", default=".", help="folder for the downloads")
    args = p.parse_args(argv)
    if not args.token:
        p.error("give --token or set CAPGRASP_TOKEN (capgrasp token create --user NAME)")
    try:
        payload = json.loads(args.payload)
    except ValueError as e:
        p.error(f"--payload is not JSON: {e}")
    os.makedirs(args.out, exist_ok=True)
    client = Client(args.url, args.token)
    try:
        obj = client.upload(args.scan, scale=args.scale, project=args.project)
        print(f"uploaded object {obj['id']}: {obj['point_count']} points, format {obj['format']}")
        body = {"kind": args.kind, **payload}
        if not args.no_object:
            body["object_id"] = obj["id"]
        job = client.json("POST", "/jobs", body)
        print(f"job {job['id']} ({job['kind']}) {job['status']}")

        def show(event, data):
            progress = data.get("progress")
            pct = f"{100 * progress:5.1f}%" if isinstance(progress, (int, float)) else "      "
            print(f"  {event:<12} {pct} {data.get('message', '')}")

        job = client.wait(job["id"], show)
        print(f"job {job['id']} {job['status']}")
        cloud = client.download(
            f"/objects/{obj['id']}/cloud", os.path.join(args.out, f"object-{obj['id']}.f32")
        )
        print(f"saved {cloud}")
        result = job.get("result") or {}
        set_id = result.get("grasp_set_id")
        if set_id is not None:
            for fmt in ("json", "csv"):
                dest = os.path.join(args.out, f"grasp-set-{set_id}.{fmt}")
                client.download(f"/grasp-sets/{set_id}/export?format={fmt}", dest)
                print(f"saved {dest}")
        if job["status"] != "succeeded":
            print(f"error: the job {job['status']}: {job.get('last_error')}", file=sys.stderr)
            return 1
        return 0
    except ApiError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2 if 400 <= e.status < 500 else 1
    except OSError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
