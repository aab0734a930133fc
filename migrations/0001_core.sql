-- Core schema: accounts, projects, scans, constraints, grasp results, annotation and review.
-- Timestamps are RFC 3339 UTC text with milliseconds, so they sort as strings.

CREATE TABLE users (
    id            INTEGER PRIMARY KEY,
    username      TEXT    NOT NULL UNIQUE,
    -- argon2 PHC string; NULL for accounts that only use API tokens.
    password_hash TEXT,
    is_admin      INTEGER NOT NULL DEFAULT 0 CHECK (is_admin IN (0, 1)),
    created_at    TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);

CREATE TABLE api_tokens (
    id           INTEGER PRIMARY KEY,
    user_id      INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    name         TEXT    NOT NULL,
    -- sha256 hex of the secret; the secret itself is shown once and never stored.
    token_hash   TEXT    NOT NULL UNIQUE,
    created_at   TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    last_used_at TEXT,
    revoked_at   TEXT
);
CREATE INDEX api_tokens_user ON api_tokens (user_id);

CREATE TABLE sessions (
    -- sha256 hex of the cookie value.
    id         TEXT    PRIMARY KEY,
    user_id    INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    csrf_token TEXT    NOT NULL,
    created_at TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    expires_at TEXT    NOT NULL
);
CREATE INDEX sessions_user ON sessions (user_id);

CREATE TABLE projects (
    id          INTEGER PRIMARY KEY,
    name        TEXT    NOT NULL UNIQUE,
    description TEXT    NOT NULL DEFAULT '',
    created_by  INTEGER REFERENCES users (id) ON DELETE SET NULL,
    created_at  TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);

CREATE TABLE project_members (
    project_id INTEGER NOT NULL REFERENCES projects (id) ON DELETE CASCADE,
    user_id    INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    role       TEXT    NOT NULL CHECK (role IN ('viewer', 'annotator', 'reviewer', 'admin')),
    added_at   TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    PRIMARY KEY (project_id, user_id)
);
CREATE INDEX project_members_user ON project_members (user_id);

CREATE TABLE objects (
    id             INTEGER PRIMARY KEY,
    project_id     INTEGER NOT NULL REFERENCES projects (id) ON DELETE CASCADE,
    name           TEXT    NOT NULL,
    -- ply, pcd, obj, stl, xyz, csv
    format         TEXT    NOT NULL,
    -- sha256 hex of the original bytes; the blob file is blobs/<sha[0..2]>/<sha>.
    sha256         TEXT    NOT NULL,
    size_bytes     INTEGER NOT NULL,
    -- metres per file unit, applied to the stored cloud
    scale          REAL    NOT NULL DEFAULT 1.0,
    point_count    INTEGER NOT NULL,
    triangle_count INTEGER NOT NULL DEFAULT 0,
    bbox_min_x     REAL    NOT NULL,
    bbox_min_y     REAL    NOT NULL,
    bbox_min_z     REAL    NOT NULL,
    bbox_max_x     REAL    NOT NULL,
    bbox_max_y     REAL    NOT NULL,
    bbox_max_z     REAL    NOT NULL,
    created_by     INTEGER REFERENCES users (id) ON DELETE SET NULL,
    created_at     TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    -- soft delete: hidden from listings, grasp sets kept for review history
    deleted_at     TEXT
);
CREATE INDEX objects_project ON objects (project_id, id);
CREATE INDEX objects_sha ON objects (sha256);

-- The cloud the viewer and the samplers read: little-endian f32 xyz triples, in metres.
CREATE TABLE object_clouds (
    object_id   INTEGER PRIMARY KEY REFERENCES objects (id) ON DELETE CASCADE,
    point_count INTEGER NOT NULL,
    points      BLOB    NOT NULL
);

CREATE TABLE constraints (
    id             INTEGER PRIMARY KEY,
    project_id     INTEGER NOT NULL REFERENCES projects (id) ON DELETE CASCADE,
    object_id      INTEGER REFERENCES objects (id) ON DELETE CASCADE,
    name           TEXT    NOT NULL,
    axis_x         REAL    NOT NULL,
    axis_y         REAL    NOT NULL,
    axis_z         REAL    NOT NULL,
    half_angle_deg REAL    NOT NULL CHECK (half_angle_deg > 0 AND half_angle_deg <= 180),
    frame          TEXT    NOT NULL DEFAULT 'object' CHECK (frame IN ('object', 'world', 'camera')),
    created_by     INTEGER REFERENCES users (id) ON DELETE SET NULL,
    created_at     TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    updated_at     TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX constraints_project ON constraints (project_id, id);
CREATE INDEX constraints_object ON constraints (object_id);

CREATE TABLE methods (
    name        TEXT PRIMARY KEY,
    description TEXT NOT NULL
);
INSERT INTO methods (name, description) VALUES
    ('capgrasp-nr', 'CAPGrasp: approach-constrained CVAE sampler, no refinement'),
    ('capgrasp-cr', 'CAPGrasp with constrained Metropolis-Hastings refinement'),
    ('capgrasp-ur', 'CAPGrasp with unconstrained Metropolis-Hastings refinement'),
    ('capgrasp-gr', 'CAPGrasp with discriminator-gradient refinement projected into the cone'),
    ('graspnet-filter', 'Unconstrained 6-DoF GraspNet-style sampler, grasps outside the cone discarded'),
    ('graspnet-filter-ur', 'graspnet-filter with unconstrained refinement'),
    ('gonet-discrete', 'GoNet-style sampler conditioned on discrete approach bins'),
    ('antipodal', 'Geometric antipodal sampler with in-cone hand search (GPD style)'),
    ('manual', 'Grasps placed by hand'),
    ('import', 'Grasps imported from a file');

CREATE TABLE grasp_sets (
    id            INTEGER PRIMARY KEY,
    project_id    INTEGER NOT NULL REFERENCES projects (id) ON DELETE CASCADE,
    object_id     INTEGER NOT NULL REFERENCES objects (id) ON DELETE CASCADE,
    constraint_id INTEGER REFERENCES constraints (id) ON DELETE SET NULL,
    name          TEXT    NOT NULL DEFAULT '',
    method        TEXT    NOT NULL REFERENCES methods (name),
    params        TEXT    NOT NULL DEFAULT '{}' CHECK (json_valid(params)),
    -- the job that produced it (jobs live in their own migration, so no foreign key)
    job_id        TEXT,
    -- a cancelled job leaves its partial results marked as such
    partial       INTEGER NOT NULL DEFAULT 0 CHECK (partial IN (0, 1)),
    grasp_count   INTEGER NOT NULL DEFAULT 0,
    review_state  TEXT    NOT NULL DEFAULT 'unreviewed'
                  CHECK (review_state IN ('unreviewed', 'in_review', 'accepted', 'rejected')),
    review_reason TEXT,
    created_by    INTEGER REFERENCES users (id) ON DELETE SET NULL,
    created_at    TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    updated_at    TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX grasp_sets_project ON grasp_sets (project_id, id);
CREATE INDEX grasp_sets_object ON grasp_sets (object_id);
CREATE INDEX grasp_sets_job ON grasp_sets (job_id);

CREATE TABLE grasps (
    id             INTEGER PRIMARY KEY,
    grasp_set_id   INTEGER NOT NULL REFERENCES grasp_sets (id) ON DELETE CASCADE,
    -- position within its set (sampling order)
    idx            INTEGER NOT NULL,
    qw REAL NOT NULL, qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL,
    px REAL NOT NULL, py REAL NOT NULL, pz REAL NOT NULL,
    score          REAL,
    in_cone        INTEGER CHECK (in_cone IN (0, 1)),
    cone_angle_deg REAL,
    sim_outcome    TEXT CHECK (sim_outcome IS NULL OR json_valid(sim_outcome)),
    UNIQUE (grasp_set_id, idx)
);

CREATE TABLE annotations (
    id         INTEGER PRIMARY KEY,
    grasp_id   INTEGER NOT NULL REFERENCES grasps (id) ON DELETE CASCADE,
    label      TEXT    NOT NULL CHECK (label IN ('good', 'bad', 'unsure')),
    comment    TEXT    NOT NULL DEFAULT '',
    author_id  INTEGER REFERENCES users (id) ON DELETE SET NULL,
    created_at TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    updated_at TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX annotations_grasp ON annotations (grasp_id);

CREATE TABLE reviews (
    id           INTEGER PRIMARY KEY,
    grasp_set_id INTEGER NOT NULL REFERENCES grasp_sets (id) ON DELETE CASCADE,
    reviewer_id  INTEGER REFERENCES users (id) ON DELETE SET NULL,
    -- the state this review moved the set to
    state        TEXT    NOT NULL CHECK (state IN ('unreviewed', 'in_review', 'accepted', 'rejected')),
    -- agree / disagree with the annotations, or plain comment
    verdict      TEXT    NOT NULL DEFAULT 'comment' CHECK (verdict IN ('agree', 'disagree', 'comment')),
    comment      TEXT    NOT NULL DEFAULT '',
    created_at   TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    updated_at   TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX reviews_set ON reviews (grasp_set_id);

-- A POST retried with the same Idempotency-Key gets the first response back.
CREATE TABLE idempotency_keys (
    user_id      INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    key          TEXT    NOT NULL,
    method       TEXT    NOT NULL,
    path         TEXT    NOT NULL,
    body_sha256  TEXT    NOT NULL,
    -- NULL while the first request is still running
    status       INTEGER,
    content_type TEXT,
    body         BLOB,
    created_at   TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    PRIMARY KEY (user_id, key)
);

CREATE TABLE activity (
    id           INTEGER PRIMARY KEY,
    project_id   INTEGER REFERENCES projects (id) ON DELETE CASCADE,
    user_id      INTEGER REFERENCES users (id) ON DELETE SET NULL,
    action       TEXT    NOT NULL,
    subject_type TEXT    NOT NULL,
    subject_id   INTEGER,
    detail       TEXT    NOT NULL DEFAULT '{}',
    created_at   TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX activity_project ON activity (project_id, id);
