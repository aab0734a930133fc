//! The REST API over real HTTP: every resource, the error cases, roles, idempotency,
//! pagination, sessions, jobs with SSE, and a restart.

mod api_common;

use api_common::*;
use reqwest::StatusCode;
use serde_json::{Value, json};

#[tokio::test]
async fn health_openapi_and_pages_answer() {
    let s = TestServer::start().await;
    let h = json_ok(s.client.get(s.url("/health")).send().await.unwrap()).await;
    assert_eq!(h["status"], "ok");
    assert_eq!(h["database"], true);

    let spec = json_ok(s.client.get(s.url("/openapi.json")).send().await.unwrap()).await;
    assert!(spec["openapi"].as_str().unwrap().starts_with("3."));
    for path in [
        "/api/v1/objects",
        "/api/v1/objects/{id}",
        "/api/v1/objects/{id}/cloud",
        "/api/v1/jobs",
        "/api/v1/jobs/{id}/events",
        "/api/v1/grasp-sets/{id}",
        "/api/v1/health",
    ] {
        assert!(
            spec["paths"][path].is_object(),
            "{path} missing from the OpenAPI document"
        );
    }
    let docs = s
        .client
        .get(format!("{}/api/docs", s.base))
        .send()
        .await
        .unwrap();
    assert_eq!(docs.status(), StatusCode::OK);
    assert!(docs.text().await.unwrap().contains("openapi.json"));
    // No frontend built in tests: the fallback page.
    let root = s.client.get(&s.base).send().await.unwrap();
    assert_eq!(root.status(), StatusCode::OK);
    assert!(root.text().await.unwrap().contains("capgrasp"));
    // Unknown API routes are problems, not HTML.
    problem(
        s.get(ADMIN_TOKEN, "/nope").send().await.unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
}

#[tokio::test]
async fn objects_upload_read_download_and_delete() {
    let s = TestServer::start().await;
    let project = s.demo_project().await;
    // The demo object is there from first start.
    let list = json_ok(s.get(ADMIN_TOKEN, "/objects").send().await.unwrap()).await;
    assert_eq!(list["items"].as_array().unwrap().len(), 1);
    assert_eq!(list["items"][0]["name"], "Demo mug");

    let bytes = blob_obj();
    let r = s
        .upload(
            ADMIN_TOKEN,
            "blob.obj",
            bytes.clone(),
            Some(project),
            Some(0.015),
        )
        .await;
    let obj = json_status(r, StatusCode::CREATED).await;
    let id = obj["id"].as_i64().unwrap();
    assert_eq!(obj["format"], "obj");
    assert_eq!(obj["name"], "blob.obj");
    assert_eq!(obj["scale"], 0.015);
    assert!(obj["triangle_count"].as_i64().unwrap() > 0);
    let extent = obj["bbox"]["max"][0].as_f64().unwrap() - obj["bbox"]["min"][0].as_f64().unwrap();
    assert!(extent > 0.01 && extent < 0.3, "scaled to metres: {extent}");

    let got = json_ok(
        s.get(ADMIN_TOKEN, &format!("/objects/{id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(got["sha256"], obj["sha256"]);

    let original = s
        .get(ADMIN_TOKEN, &format!("/objects/{id}/original"))
        .send()
        .await
        .unwrap();
    assert_eq!(original.status(), StatusCode::OK);
    assert_eq!(
        original.bytes().await.unwrap().to_vec(),
        bytes,
        "byte for byte"
    );

    let cloud = s
        .get(ADMIN_TOKEN, &format!("/objects/{id}/cloud"))
        .send()
        .await
        .unwrap();
    assert_eq!(cloud.status(), StatusCode::OK);
    assert_eq!(cloud.headers()["content-type"], "application/octet-stream");
    let count: usize = cloud.headers()["x-point-count"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    let body = cloud.bytes().await.unwrap();
    assert_eq!(body.len(), count * 12);
    assert!(count > 1000);
    let x0 = f32::from_le_bytes(body[0..4].try_into().unwrap()) as f64;
    assert!(x0 >= obj["bbox"]["min"][0].as_f64().unwrap() - 1e-4);
    assert!(x0 <= obj["bbox"]["max"][0].as_f64().unwrap() + 1e-4);

    // A point cloud keeps its points; the format comes from the name.
    let r = s
        .upload(ADMIN_TOKEN, "cube.xyz", cube_xyz(), Some(project), None)
        .await;
    let cube = json_status(r, StatusCode::CREATED).await;
    assert_eq!(cube["point_count"], 8);
    assert_eq!(cube["format"], "xyz");

    // Filters.
    let objs = json_ok(
        s.get(ADMIN_TOKEN, "/objects?format=xyz")
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(objs["items"].as_array().unwrap().len(), 1);
    let objs = json_ok(s.get(ADMIN_TOKEN, "/objects?q=BLOB").send().await.unwrap()).await;
    assert_eq!(objs["items"][0]["id"], id);

    // Rename.
    let renamed = json_ok(
        s.patch(
            ADMIN_TOKEN,
            &format!("/objects/{id}"),
            &json!({"name": "Blob 000"}),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(renamed["name"], "Blob 000");

    // Soft delete: gone from the listing, still readable by id, listed on request.
    let r = s
        .delete(ADMIN_TOKEN, &format!("/objects/{id}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    let objs = json_ok(s.get(ADMIN_TOKEN, "/objects").send().await.unwrap()).await;
    assert!(
        objs["items"]
            .as_array()
            .unwrap()
            .iter()
            .all(|o| o["id"] != id)
    );
    let got = json_ok(
        s.get(ADMIN_TOKEN, &format!("/objects/{id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert!(got["deleted_at"].is_string());
    let objs = json_ok(
        s.get(ADMIN_TOKEN, "/objects?include_deleted=true")
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert!(
        objs["items"]
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o["id"] == id)
    );
    problem(
        s.delete(ADMIN_TOKEN, &format!("/objects/{id}"))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;

    // Purge removes the row and the blob file.
    let sha = obj["sha256"].as_str().unwrap();
    let blob_path = s.dir.join("blobs").join(&sha[..2]).join(sha);
    assert!(blob_path.exists());
    let r = s
        .delete(ADMIN_TOKEN, &format!("/objects/{id}?purge=true"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    assert!(!blob_path.exists());
    problem(
        s.get(ADMIN_TOKEN, &format!("/objects/{id}"))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
}

#[tokio::test]
async fn bad_requests_get_problem_documents() {
    let s = TestServer::start().await;
    let project = s.demo_project().await;
    // Missing and wrong credentials.
    problem(
        s.client.get(s.url("/objects")).send().await.unwrap(),
        StatusCode::UNAUTHORIZED,
    )
    .await;
    problem(
        s.get("nope", "/objects").send().await.unwrap(),
        StatusCode::UNAUTHORIZED,
    )
    .await;
    // Bad JSON, wrong types, missing content type.
    let r = s
        .client
        .post(s.url("/constraints"))
        .bearer_auth(ADMIN_TOKEN)
        .header("content-type", "application/json")
        .body("{not json")
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::BAD_REQUEST).await;
    let r = s
        .post(
            ADMIN_TOKEN,
            "/constraints",
            &json!({"project_id": project, "axis": "up", "half_angle_deg": 30}),
        )
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
    let r = s
        .client
        .post(s.url("/constraints"))
        .bearer_auth(ADMIN_TOKEN)
        .body("{}")
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::UNSUPPORTED_MEDIA_TYPE).await;
    // Values of the right type that make no sense.
    let r = s
        .post(
            ADMIN_TOKEN,
            "/constraints",
            &json!({"project_id": project, "axis": [0, 0, 0], "half_angle_deg": 30}),
        )
        .send()
        .await
        .unwrap();
    let p = problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
    assert!(p["detail"].as_str().unwrap().contains("axis"), "{p}");
    let r = s
        .post(
            ADMIN_TOKEN,
            "/constraints",
            &json!({"project_id": project, "axis": [0, 0, 1], "half_angle_deg": 0}),
        )
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
    // Unknown ids, and ids that are not ids.
    for path in [
        "/objects/999999",
        "/constraints/999999",
        "/grasp-sets/999999",
        "/grasps/999999",
        "/annotations/999999",
        "/reviews/999999",
        "/objects/999999/cloud",
        "/projects/999999",
        "/jobs/00000000-0000-0000-0000-000000000000",
    ] {
        problem(
            s.get(ADMIN_TOKEN, path).send().await.unwrap(),
            StatusCode::NOT_FOUND,
        )
        .await;
    }
    problem(
        s.get(ADMIN_TOKEN, "/objects/abc").send().await.unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;
    problem(
        s.get(ADMIN_TOKEN, "/objects?limit=0").send().await.unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;
    problem(
        s.get(ADMIN_TOKEN, "/objects?cursor=xyz")
            .send()
            .await
            .unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;
    problem(
        s.get(ADMIN_TOKEN, "/objects?limit=ten")
            .send()
            .await
            .unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;

    // Oversized upload: 413 problem, nothing stored.
    let big = vec![b'1'; UPLOAD_LIMIT as usize + 10];
    let r = s
        .upload(ADMIN_TOKEN, "big.xyz", big, Some(project), None)
        .await;
    problem(r, StatusCode::PAYLOAD_TOO_LARGE).await;
    // Malformed scan: 422 with the parser's words.
    let r = s
        .upload(
            ADMIN_TOKEN,
            "broken.ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n".to_vec(),
            Some(project),
            None,
        )
        .await;
    let p = problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
    assert_eq!(p["type"], "urn:capgrasp:problem:malformed-scan");
    let r = s
        .upload(
            ADMIN_TOKEN,
            "notes.docx",
            b"hello".to_vec(),
            Some(project),
            None,
        )
        .await;
    problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
    let r = s
        .upload(
            ADMIN_TOKEN,
            "cube.xyz",
            cube_xyz(),
            Some(project),
            Some(-1.0),
        )
        .await;
    problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
    // No file field.
    let form = reqwest::multipart::Form::new().text("name", "x");
    let r = s
        .client
        .post(s.url("/objects"))
        .bearer_auth(ADMIN_TOKEN)
        .multipart(form)
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
    // Only the demo object was stored, and no blob is left behind.
    let objs = json_ok(s.get(ADMIN_TOKEN, "/objects").send().await.unwrap()).await;
    assert_eq!(objs["items"].as_array().unwrap().len(), 1);
    // Each process writes its temporary files in its own folder under blobs/tmp.
    let parts = std::fs::read_dir(s.dir.join("blobs/tmp"))
        .unwrap()
        .flat_map(|d| std::fs::read_dir(d.unwrap().path()).unwrap())
        .filter(|f| {
            f.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|e| e == "part")
        })
        .count();
    assert_eq!(parts, 0, "no partial uploads left");
}

#[tokio::test]
async fn roles_are_enforced_and_other_projects_are_invisible() {
    let s = TestServer::start().await;
    let demo = s.demo_project().await;
    let viewer = s.user("vera", Some((demo, "viewer"))).await;
    let annotator = s.user("anna", Some((demo, "annotator"))).await;
    let reviewer = s.user("rob", Some((demo, "reviewer"))).await;
    let outsider = s.user("otto", None).await;

    let objs = json_ok(s.get(&viewer, "/objects").send().await.unwrap()).await;
    let demo_obj = objs["items"][0]["id"].as_i64().unwrap();

    // A viewer reads but cannot write.
    json_ok(
        s.get(&viewer, &format!("/objects/{demo_obj}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    problem(
        s.upload(&viewer, "cube.xyz", cube_xyz(), Some(demo), None)
            .await,
        StatusCode::FORBIDDEN,
    )
    .await;
    let cone = json!({"object_id": demo_obj, "axis": [0, 0, 1], "half_angle_deg": 30});
    problem(
        s.post(&viewer, "/constraints", &cone).send().await.unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;
    problem(
        s.delete(&viewer, &format!("/objects/{demo_obj}"))
            .send()
            .await
            .unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;
    let set_body = json!({"object_id": demo_obj, "method": "manual",
        "grasps": [{"q": [1, 0, 0, 0], "p": [0, 0, 0.2]}]});
    problem(
        s.post(&viewer, "/grasp-sets", &set_body)
            .send()
            .await
            .unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;
    problem(
        s.post(
            &viewer,
            "/jobs",
            &json!({"kind": "noop", "project_id": demo}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;

    // An annotator writes, but cannot review or purge.
    let set = json_status(
        s.post(&annotator, "/grasp-sets", &set_body)
            .send()
            .await
            .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let set_id = set["id"].as_i64().unwrap();
    let grasp_id = set["grasps"][0]["id"].as_i64().unwrap();
    json_status(
        s.post(
            &annotator,
            "/annotations",
            &json!({"grasp_id": grasp_id, "label": "good"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    problem(
        s.post(
            &viewer,
            "/annotations",
            &json!({"grasp_id": grasp_id, "label": "bad"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;
    let review = json!({"grasp_set_id": set_id, "state": "accepted", "verdict": "agree"});
    problem(
        s.post(&annotator, "/reviews", &review)
            .send()
            .await
            .unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;
    problem(
        s.delete(&annotator, &format!("/objects/{demo_obj}?purge=true"))
            .send()
            .await
            .unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;
    json_status(
        s.post(&reviewer, "/reviews", &review).send().await.unwrap(),
        StatusCode::CREATED,
    )
    .await;
    // Members are managed by project admins only.
    problem(
        s.post(
            &reviewer,
            &format!("/projects/{demo}/members"),
            &json!({"username": "otto", "role": "admin"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;
    problem(
        s.post(&annotator, "/users", &json!({"username": "mallory"}))
            .send()
            .await
            .unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;

    // Someone outside the project sees nothing of it: 404, not 403, and empty lists.
    for path in [
        format!("/objects/{demo_obj}"),
        format!("/objects/{demo_obj}/cloud"),
        format!("/objects/{demo_obj}/original"),
        format!("/grasp-sets/{set_id}"),
        format!("/grasps/{grasp_id}"),
        format!("/projects/{demo}"),
    ] {
        problem(
            s.get(&outsider, &path).send().await.unwrap(),
            StatusCode::NOT_FOUND,
        )
        .await;
    }
    problem(
        s.post(&outsider, "/constraints", &cone)
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    problem(
        s.post(
            &outsider,
            "/annotations",
            &json!({"grasp_id": grasp_id, "label": "bad"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    for path in [
        "/objects",
        "/grasp-sets",
        "/annotations",
        "/reviews",
        "/constraints",
        "/jobs",
    ] {
        let v = json_ok(s.get(&outsider, path).send().await.unwrap()).await;
        assert_eq!(v["items"].as_array().unwrap().len(), 0, "{path} leaks: {v}");
    }
    problem(
        s.get(&outsider, &format!("/objects?project_id={demo}"))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;

    // The outsider's own project is theirs alone.
    let own = json_status(
        s.post(&outsider, "/projects", &json!({"name": "Otto's"}))
            .send()
            .await
            .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let own_id = own["id"].as_i64().unwrap();
    let r = s
        .upload(&outsider, "cube.xyz", cube_xyz(), Some(own_id), None)
        .await;
    let cube = json_status(r, StatusCode::CREATED).await;
    problem(
        s.get(&viewer, &format!("/objects/{}", cube["id"]))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    // A grasp set cannot point at a constraint of another project.
    let c = json_status(
        s.post(
            &outsider,
            "/constraints",
            &json!({"object_id": cube["id"], "axis": [0, 0, 1], "half_angle_deg": 30}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let cross = json!({"object_id": demo_obj, "method": "manual", "constraint_id": c["id"]});
    problem(
        s.post(&annotator, "/grasp-sets", &cross)
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
}

#[tokio::test]
async fn constraints_grasp_sets_annotations_and_reviews() {
    let s = TestServer::start().await;
    let objs = json_ok(s.get(ADMIN_TOKEN, "/objects").send().await.unwrap()).await;
    let obj = objs["items"][0]["id"].as_i64().unwrap();

    // Constraints: create (axis normalised), get, list by object, update, delete.
    let c = json_status(
        s.post(ADMIN_TOKEN, "/constraints", &json!({"object_id": obj, "name": "top-down", "axis": [0, 0, -2], "half_angle_deg": 30}))
            .send()
            .await
            .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let cid = c["id"].as_i64().unwrap();
    assert_eq!(c["axis"], json!([0.0, 0.0, -1.0]));
    assert_eq!(c["frame"], "object");
    let got = json_ok(
        s.get(ADMIN_TOKEN, &format!("/constraints/{cid}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(got["name"], "top-down");
    let list = json_ok(
        s.get(ADMIN_TOKEN, &format!("/constraints?object_id={obj}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(list["items"].as_array().unwrap().len(), 1);
    let upd = json_ok(
        s.patch(
            ADMIN_TOKEN,
            &format!("/constraints/{cid}"),
            &json!({"half_angle_deg": 45, "name": "wide"}),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(upd["half_angle_deg"], 45.0);
    assert_eq!(upd["name"], "wide");
    problem(
        s.patch(
            ADMIN_TOKEN,
            &format!("/constraints/{cid}"),
            &json!({"half_angle_deg": 200}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    problem(
        s.patch(
            ADMIN_TOKEN,
            &format!("/constraints/{cid}"),
            &json!({"colour": "red"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;

    // A grasp set with two grasps: identity (approach +z, outside a -z cone) and one
    // flipped about x (approach -z, inside). in_cone is computed from the constraint.
    let body = json!({
        "object_id": obj, "constraint_id": cid, "name": "hand-made", "method": "manual",
        "params": {"note": "test"},
        "grasps": [
            {"q": [1, 0, 0, 0], "p": [0, 0, 0.2], "score": 0.25},
            {"q": [0, 1, 0, 0], "p": [0, 0, 0.2], "score": 0.75, "sim_outcome": {"success": true}}
        ]
    });
    let set = json_status(
        s.post(ADMIN_TOKEN, "/grasp-sets", &body)
            .send()
            .await
            .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let set_id = set["id"].as_i64().unwrap();
    assert_eq!(set["grasp_count"], 2);
    assert_eq!(set["review_state"], "unreviewed");
    assert_eq!(set["constraint"]["id"], cid);
    let g = set["grasps"].as_array().unwrap();
    assert_eq!(g[0]["in_cone"], false);
    assert_eq!(g[1]["in_cone"], true);
    assert!((g[0]["cone_angle_deg"].as_f64().unwrap() - 180.0).abs() < 1e-6);
    assert!(g[1]["cone_angle_deg"].as_f64().unwrap().abs() < 1e-6);
    let (g0, g1) = (g[0]["id"].as_i64().unwrap(), g[1]["id"].as_i64().unwrap());

    problem(
        s.post(
            ADMIN_TOKEN,
            "/grasp-sets",
            &json!({"object_id": obj, "method": "no-such-method"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    problem(
        s.post(ADMIN_TOKEN, "/grasp-sets", &json!({"object_id": obj, "method": "manual", "grasps": [{"q": [0, 0, 0, 0], "p": [0, 0, 0]}]}))
            .send()
            .await
            .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;

    // Add a grasp, read it, record a simulated outcome.
    let added = json_status(
        s.post(
            ADMIN_TOKEN,
            &format!("/grasp-sets/{set_id}/grasps"),
            &json!({"grasps": [{"q": [1, 0, 0, 0], "p": [0.01, 0, 0.2]}]}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let g2 = added[0]["id"].as_i64().unwrap();
    assert_eq!(added[0]["idx"], 2);
    let upd = json_ok(
        s.patch(
            ADMIN_TOKEN,
            &format!("/grasps/{g2}"),
            &json!({"score": 0.5, "sim_outcome": {"success": false}}),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(upd["score"], 0.5);
    assert_eq!(upd["sim_outcome"]["success"], false);
    let grasps = json_ok(
        s.get(ADMIN_TOKEN, &format!("/grasp-sets/{set_id}/grasps"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(grasps.as_array().unwrap().len(), 3);
    let set_upd = json_ok(
        s.patch(
            ADMIN_TOKEN,
            &format!("/grasp-sets/{set_id}"),
            &json!({"name": "renamed"}),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(set_upd["name"], "renamed");
    assert_eq!(set_upd["grasp_count"], 3);
    let listed = json_ok(
        s.get(
            ADMIN_TOKEN,
            &format!("/grasp-sets?object_id={obj}&method=manual"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(listed["items"].as_array().unwrap().len(), 1);
    assert!(listed["items"][0].get("grasps").is_none());

    // Annotations: on a grasp, listed per set, shown with the set, updated, deleted.
    let demo = s.demo_project().await;
    let other = s.user("alice", Some((demo, "annotator"))).await;
    let a = json_status(
        s.post(
            ADMIN_TOKEN,
            &format!("/grasps/{g0}/annotations"),
            &json!({"label": "bad", "comment": "misses the handle"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let aid = a["id"].as_i64().unwrap();
    assert_eq!(a["author"], "admin");
    assert_eq!(a["grasp_set_id"], set_id);
    json_status(
        s.post(
            &other,
            "/annotations",
            &json!({"grasp_id": g1, "label": "good"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    problem(
        s.post(
            ADMIN_TOKEN,
            "/annotations",
            &json!({"grasp_id": g1, "label": "great"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    let anns = json_ok(
        s.get(ADMIN_TOKEN, &format!("/annotations?grasp_set_id={set_id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(anns["items"].as_array().unwrap().len(), 2);
    let detail = json_ok(
        s.get(ADMIN_TOKEN, &format!("/grasp-sets/{set_id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(detail["grasps"][0]["annotations"][0]["label"], "bad");
    assert_eq!(detail["grasps"][1]["annotations"][0]["author"], "alice");
    let one = json_ok(
        s.get(ADMIN_TOKEN, &format!("/grasps/{g0}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(one["annotations"].as_array().unwrap().len(), 1);
    // Only the author (or a project admin) edits an annotation.
    problem(
        s.patch(
            &other,
            &format!("/annotations/{aid}"),
            &json!({"label": "good"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;
    let upd = json_ok(
        s.patch(
            ADMIN_TOKEN,
            &format!("/annotations/{aid}"),
            &json!({"label": "unsure"}),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(upd["label"], "unsure");
    assert_eq!(upd["comment"], "misses the handle");
    json_ok(
        s.get(ADMIN_TOKEN, &format!("/annotations/{aid}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    let r = s
        .delete(ADMIN_TOKEN, &format!("/annotations/{aid}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    problem(
        s.get(ADMIN_TOKEN, &format!("/annotations/{aid}"))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;

    // Reviews move the set's state; rejecting needs a reason.
    problem(
        s.post(
            ADMIN_TOKEN,
            "/reviews",
            &json!({"grasp_set_id": set_id, "state": "rejected"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    let r1 = json_status(
        s.post(
            ADMIN_TOKEN,
            "/reviews",
            &json!({"grasp_set_id": set_id, "state": "in_review"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let r2 = json_status(
        s.post(ADMIN_TOKEN, "/reviews", &json!({"grasp_set_id": set_id, "state": "rejected", "verdict": "disagree", "comment": "half the grasps collide"}))
            .send()
            .await
            .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(r2["reviewer"], "admin");
    let set_now = json_ok(
        s.get(ADMIN_TOKEN, &format!("/grasp-sets/{set_id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(set_now["review_state"], "rejected");
    assert_eq!(set_now["review_reason"], "half the grasps collide");
    let reviews = json_ok(
        s.get(ADMIN_TOKEN, &format!("/reviews?grasp_set_id={set_id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(reviews["items"].as_array().unwrap().len(), 2);
    assert_eq!(reviews["items"][0]["id"], r2["id"], "newest first");
    let upd = json_ok(
        s.patch(
            ADMIN_TOKEN,
            &format!("/reviews/{}", r1["id"]),
            &json!({"comment": "started"}),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(upd["comment"], "started");
    let filtered = json_ok(
        s.get(ADMIN_TOKEN, "/grasp-sets?review_state=rejected")
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(filtered["items"].as_array().unwrap().len(), 1);
    problem(
        s.get(ADMIN_TOKEN, "/grasp-sets?review_state=maybe")
            .send()
            .await
            .unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;

    // Exports.
    let csv = s
        .get(
            ADMIN_TOKEN,
            &format!("/grasp-sets/{set_id}/export?format=csv"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(csv.status(), StatusCode::OK);
    assert!(
        csv.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/csv")
    );
    let text = csv.text().await.unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4);
    assert!(lines[0].starts_with("grasp_set_id,grasp_id,idx,method,qw"));
    assert!(lines[2].contains(",0.75,true,"), "{}", lines[2]);
    assert!(
        lines[2].ends_with("\"{\"\"success\"\":true}\""),
        "{}",
        lines[2]
    );
    let js = json_ok(
        s.get(
            ADMIN_TOKEN,
            &format!("/grasp-sets/{set_id}/export?format=json"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(js["grasps"].as_array().unwrap().len(), 3);
    problem(
        s.get(
            ADMIN_TOKEN,
            &format!("/grasp-sets/{set_id}/export?format=xml"),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;

    // The activity log saw it all.
    let act = json_ok(
        s.get(ADMIN_TOKEN, &format!("/projects/{demo}/activity?limit=100"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    let actions: Vec<&str> = act["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["action"].as_str().unwrap())
        .collect();
    for want in [
        "object.created",
        "constraint.created",
        "grasp_set.created",
        "annotation.created",
        "review.created",
    ] {
        assert!(actions.contains(&want), "{want} missing from {actions:?}");
    }
    let methods = json_ok(s.get(ADMIN_TOKEN, "/methods").send().await.unwrap()).await;
    assert!(
        methods
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m["name"] == "capgrasp-cr")
    );

    // Deleting the constraint keeps the grasps.
    let r = s
        .delete(ADMIN_TOKEN, &format!("/constraints/{cid}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    let after = json_ok(
        s.get(ADMIN_TOKEN, &format!("/grasp-sets/{set_id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert!(after["constraint_id"].is_null());
    assert_eq!(after["grasps"].as_array().unwrap().len(), 3);
}

#[tokio::test]
async fn idempotency_keys_replay_or_reject() {
    let s = TestServer::start().await;
    let project = s.demo_project().await;
    let body = json!({"project_id": project, "name": "k", "axis": [0, 0, 1], "half_angle_deg": 20});
    let send = |b: &Value, key: &str| {
        s.post(ADMIN_TOKEN, "/constraints", b)
            .header("Idempotency-Key", key.to_string())
            .send()
    };
    let first = send(&body, "key-1").await.unwrap();
    assert_eq!(first.status(), StatusCode::CREATED);
    assert!(first.headers().get("idempotent-replayed").is_none());
    let first = first.text().await.unwrap();
    let again = send(&body, "key-1").await.unwrap();
    assert_eq!(again.status(), StatusCode::CREATED);
    assert_eq!(again.headers()["idempotent-replayed"], "true");
    assert_eq!(again.text().await.unwrap(), first);
    let list = json_ok(s.get(ADMIN_TOKEN, "/constraints").send().await.unwrap()).await;
    assert_eq!(list["items"].as_array().unwrap().len(), 1, "created once");

    let other =
        json!({"project_id": project, "name": "k", "axis": [0, 0, 1], "half_angle_deg": 25});
    let p = problem(
        send(&other, "key-1").await.unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(p["type"], "urn:capgrasp:problem:idempotency-key-reused");
    // A different key is a different request.
    assert_eq!(
        send(&body, "key-2").await.unwrap().status(),
        StatusCode::CREATED
    );
    // Keys are per user: another user's same key is theirs.
    let bob = s.user("bob", Some((project, "annotator"))).await;
    let r = s
        .post(&bob, "/constraints", &body)
        .header("Idempotency-Key", "key-1")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::CREATED);
    assert!(r.headers().get("idempotent-replayed").is_none());

    // An error response is replayed too (the request was handled).
    let bad = json!({"project_id": project, "axis": [0, 0, 0], "half_angle_deg": 20});
    problem(
        send(&bad, "key-3").await.unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    let r = send(&bad, "key-3").await.unwrap();
    assert_eq!(r.headers()["idempotent-replayed"], "true");

    // A retried upload (new multipart boundary, same content) is stored once.
    let up = || async {
        let form = reqwest::multipart::Form::new()
            .text("project", project.to_string())
            .part(
                "file",
                reqwest::multipart::Part::bytes(cube_xyz()).file_name("cube.xyz"),
            );
        s.client
            .post(s.url("/objects"))
            .bearer_auth(ADMIN_TOKEN)
            .header("Idempotency-Key", "upload-1")
            .multipart(form)
            .send()
            .await
            .unwrap()
    };
    let a = json_status(up().await, StatusCode::CREATED).await;
    let b = json_status(up().await, StatusCode::CREATED).await;
    assert_eq!(a["id"], b["id"]);
    let objs = json_ok(s.get(ADMIN_TOKEN, "/objects").send().await.unwrap()).await;
    assert_eq!(objs["items"].as_array().unwrap().len(), 2);
    problem(
        s.post(ADMIN_TOKEN, "/constraints", &body)
            .header("Idempotency-Key", "")
            .send()
            .await
            .unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;
}

#[tokio::test]
async fn listings_paginate_with_cursors() {
    let s = TestServer::start().await;
    let project = s.demo_project().await;
    for i in 0..7 {
        let body = json!({"project_id": project, "name": format!("c{i}"), "axis": [0, 0, 1], "half_angle_deg": 10 + i});
        assert_eq!(
            s.post(ADMIN_TOKEN, "/constraints", &body)
                .send()
                .await
                .unwrap()
                .status(),
            StatusCode::CREATED
        );
    }
    let mut seen = Vec::new();
    let mut cursor: Option<String> = None;
    let mut pages = 0;
    loop {
        let path = match &cursor {
            Some(c) => format!("/constraints?limit=3&cursor={c}"),
            None => "/constraints?limit=3".to_string(),
        };
        let page = json_ok(s.get(ADMIN_TOKEN, &path).send().await.unwrap()).await;
        pages += 1;
        for c in page["items"].as_array().unwrap() {
            seen.push(c["name"].as_str().unwrap().to_string());
        }
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_string()),
            None => break,
        }
    }
    assert_eq!(pages, 3);
    let want: Vec<String> = (0..7).rev().map(|i| format!("c{i}")).collect();
    assert_eq!(seen, want, "newest first, each once");
    // Exactly one page's worth: no empty trailing page.
    let page = json_ok(
        s.get(ADMIN_TOKEN, "/constraints?limit=7")
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert!(page.get("next_cursor").is_none());
}

#[tokio::test]
async fn browser_sessions_need_csrf_tokens() {
    let s = TestServer::start().await;
    let r = s
        .client
        .post(s.url("/auth/login"))
        .json(&json!({"username": "admin", "password": "wrong"}))
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::UNAUTHORIZED).await;
    let r = s
        .client
        .post(s.url("/auth/login"))
        .json(&json!({"username": "admin", "password": ADMIN_PASSWORD}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let cookies: Vec<String> = r
        .headers()
        .get_all("set-cookie")
        .iter()
        .map(|v| v.to_str().unwrap().to_string())
        .collect();
    let session = cookies
        .iter()
        .find(|c| c.starts_with("capgrasp_session="))
        .unwrap();
    assert!(session.contains("HttpOnly") && session.contains("SameSite=Lax"));
    let session = session.split(';').next().unwrap().to_string();
    let body: Value = r.json().await.unwrap();
    let csrf = body["csrf_token"].as_str().unwrap().to_string();
    assert_eq!(body["user"]["username"], "admin");

    let me = json_ok(
        s.client
            .get(s.url("/auth/me"))
            .header("cookie", &session)
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(me["user"]["is_admin"], true);
    assert_eq!(me["csrf_token"], csrf);
    let project = s.demo_project().await;
    let body = json!({"project_id": project, "axis": [0, 0, 1], "half_angle_deg": 20});
    let r = s
        .client
        .post(s.url("/constraints"))
        .header("cookie", &session)
        .json(&body)
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::FORBIDDEN).await;
    let r = s
        .client
        .post(s.url("/constraints"))
        .header("cookie", &session)
        .header("x-csrf-token", "forged")
        .json(&body)
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::FORBIDDEN).await;
    let r = s
        .client
        .post(s.url("/constraints"))
        .header("cookie", &session)
        .header("x-csrf-token", &csrf)
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::CREATED);
    let r = s
        .client
        .post(s.url("/auth/logout"))
        .header("cookie", &session)
        .header("x-csrf-token", &csrf)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    problem(
        s.client
            .get(s.url("/auth/me"))
            .header("cookie", &session)
            .send()
            .await
            .unwrap(),
        StatusCode::UNAUTHORIZED,
    )
    .await;

    // Tokens: list, revoke, and a revoked token no longer works.
    let t = json_status(
        s.post(ADMIN_TOKEN, "/tokens", &json!({"name": "tmp"}))
            .send()
            .await
            .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let secret = t["token"].as_str().unwrap();
    json_ok(s.get(secret, "/auth/me").send().await.unwrap()).await;
    let list = json_ok(s.get(ADMIN_TOKEN, "/tokens").send().await.unwrap()).await;
    assert!(list.as_array().unwrap().len() >= 2);
    let r = s
        .delete(ADMIN_TOKEN, &format!("/tokens/{}", t["info"]["id"]))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    problem(
        s.get(secret, "/auth/me").send().await.unwrap(),
        StatusCode::UNAUTHORIZED,
    )
    .await;
}

#[tokio::test]
async fn a_restart_keeps_everything() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = TestServer::start_in(tmp.path()).await;
    let project = s.demo_project().await;
    let obj = json_status(
        s.upload(ADMIN_TOKEN, "cube.xyz", cube_xyz(), Some(project), None)
            .await,
        StatusCode::CREATED,
    )
    .await;
    let bob = s.user("bob", Some((project, "viewer"))).await;
    s.stop().await;

    let mut s = TestServer::start_in(tmp.path()).await;
    let got = json_ok(
        s.get(&bob, &format!("/objects/{}", obj["id"]))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(got["sha256"], obj["sha256"]);
    let cloud = s
        .get(&bob, &format!("/objects/{}/cloud", obj["id"]))
        .send()
        .await
        .unwrap();
    assert_eq!(cloud.bytes().await.unwrap().len(), 8 * 12);
    let projects = json_ok(s.get(ADMIN_TOKEN, "/projects").send().await.unwrap()).await;
    assert_eq!(
        projects["items"].as_array().unwrap().len(),
        1,
        "seeded once"
    );
    s.stop().await;
}

#[tokio::test]
async fn jobs_enqueue_stream_and_cancel() {
    let s = TestServer::start().await;
    let project = s.demo_project().await;
    // Invalid payloads and kinds fail at enqueue.
    problem(
        s.post(
            ADMIN_TOKEN,
            "/jobs",
            &json!({"kind": "sleep", "project_id": project}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    problem(
        s.post(
            ADMIN_TOKEN,
            "/jobs",
            &json!({"kind": "no-such-kind", "project_id": project}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    problem(
        s.post(ADMIN_TOKEN, "/jobs", &json!({"ms": 1}))
            .send()
            .await
            .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;

    let job = json_status(
        s.post(
            ADMIN_TOKEN,
            "/jobs",
            &json!({"kind": "sleep", "ms": 300, "project_id": project}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::ACCEPTED,
    )
    .await;
    let id = job["id"].as_str().unwrap().to_string();
    assert_eq!(job["kind"], "sleep");

    // The SSE stream delivers every event up to the terminal one, then ends.
    let events = read_sse(&s, &id, None).await;
    let kinds: Vec<&str> = events.iter().map(|(_, k, _)| k.as_str()).collect();
    assert_eq!(*kinds.last().unwrap(), "succeeded", "{kinds:?}");
    assert!(kinds.contains(&"running"), "{kinds:?}");
    let (last_id, _, data) = events.last().unwrap();
    assert_eq!(data["status"], "succeeded");
    // Resuming after an event replays only what followed it.
    let first_id = &events[0].0;
    let resumed = read_sse(&s, &id, Some(first_id)).await;
    assert_eq!(resumed.len(), events.len() - 1);
    assert_eq!(&resumed.last().unwrap().0, last_id);
    // Resuming after the end returns at once with nothing.
    assert!(read_sse(&s, &id, Some(last_id)).await.is_empty());

    let got = json_ok(
        s.get(ADMIN_TOKEN, &format!("/jobs/{id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(got["status"], "succeeded");
    let list = json_ok(
        s.get(ADMIN_TOKEN, "/jobs?status=succeeded")
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(list["items"][0]["id"], id.as_str());

    // Cancel a long job: it stops.
    let long = json_status(
        s.post(
            ADMIN_TOKEN,
            "/jobs",
            &json!({"kind": "sleep", "ms": 60000, "project_id": project}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::ACCEPTED,
    )
    .await;
    let long_id = long["id"].as_str().unwrap();
    let r = s
        .client
        .post(s.url(&format!("/jobs/{long_id}/cancel")))
        .bearer_auth(ADMIN_TOKEN)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let events = tokio::time::timeout(
        std::time::Duration::from_secs(10),
        read_sse(&s, long_id, None),
    )
    .await
    .expect("a cancelled job's stream ends");
    assert_eq!(events.last().unwrap().1, "cancelled");

    // Jobs of a project are invisible outside it.
    let outsider = s.user("otto", None).await;
    problem(
        s.get(&outsider, &format!("/jobs/{id}"))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    problem(
        s.get(&outsider, &format!("/jobs/{id}/events"))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
}

/// Read a job's SSE stream to its end: (id, event, data) per event.
async fn read_sse(s: &TestServer, job: &str, last: Option<&str>) -> Vec<(String, String, Value)> {
    use futures::StreamExt;
    let mut req = s.get(ADMIN_TOKEN, &format!("/jobs/{job}/events"));
    if let Some(l) = last {
        req = req.header("Last-Event-ID", l);
    }
    let r = req.send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert!(
        r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/event-stream")
    );
    let mut stream = r.bytes_stream();
    let mut buf = String::new();
    while let Some(chunk) = stream.next().await {
        buf.push_str(&String::from_utf8_lossy(&chunk.unwrap()));
    }
    let mut out = Vec::new();
    for block in buf.split("\n\n") {
        let (mut id, mut event, mut data) = (String::new(), String::new(), String::new());
        for line in block.lines() {
            if let Some(v) = line.strip_prefix("id:") {
                id = v.trim().to_string();
            } else if let Some(v) = line.strip_prefix("event:") {
                event = v.trim().to_string();
            } else if let Some(v) = line.strip_prefix("data:") {
                data.push_str(v.trim());
            }
        }
        if !event.is_empty() {
            out.push((id, event, serde_json::from_str(&data).unwrap()));
        }
    }
    out
}

#[tokio::test]
async fn concurrent_writers_never_see_a_locked_database() {
    let s = TestServer::start().await;
    let project = s.demo_project().await;
    let objs = json_ok(s.get(ADMIN_TOKEN, "/objects").send().await.unwrap()).await;
    let obj = objs["items"][0]["id"].as_i64().unwrap();
    let mut tasks = Vec::new();
    for i in 0..48 {
        let client = s.client.clone();
        let base = s.url("");
        tasks.push(tokio::spawn(async move {
            let r = match i % 3 {
                0 => {
                    client
                        .post(format!("{base}/constraints"))
                        .bearer_auth(ADMIN_TOKEN)
                        .json(&json!({"project_id": project, "axis": [0, 0, 1], "half_angle_deg": 10 + i}))
                        .send()
                        .await
                }
                1 => {
                    client
                        .post(format!("{base}/grasp-sets"))
                        .bearer_auth(ADMIN_TOKEN)
                        .json(&json!({"object_id": obj, "method": "manual",
                            "grasps": (0..50).map(|k| json!({"q": [1, 0, 0, 0], "p": [0, 0, k as f64 * 0.001]})).collect::<Vec<_>>()}))
                        .send()
                        .await
                }
                _ => {
                    let form = reqwest::multipart::Form::new()
                        .text("project", project.to_string())
                        .part("file", reqwest::multipart::Part::bytes(cube_xyz()).file_name(format!("c{i}.xyz")));
                    client.post(format!("{base}/objects")).bearer_auth(ADMIN_TOKEN).multipart(form).send().await
                }
            };
            let r = r.unwrap();
            let status = r.status();
            (status, r.text().await.unwrap())
        }));
    }
    for t in tasks {
        let (status, body) = t.await.unwrap();
        assert_eq!(status, StatusCode::CREATED, "{body}");
    }
    let sets = json_ok(
        s.get(ADMIN_TOKEN, "/grasp-sets?limit=100")
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(sets["items"].as_array().unwrap().len(), 16);
    assert!(
        sets["items"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["grasp_count"] == 50)
    );
    let objs = json_ok(
        s.get(ADMIN_TOKEN, "/objects?limit=100")
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(objs["items"].as_array().unwrap().len(), 17);
}
