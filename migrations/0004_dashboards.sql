-- Dashboards and review: benchmark runs registered with their metrics, per-annotation
-- agree/disagree votes by reviewers, and the indexes the dashboard listings page through.

-- One finished (or partial) run of the simulation benchmark (the paper's section VI-A).
CREATE TABLE benchmark_runs (
    id          INTEGER PRIMARY KEY,
    project_id  INTEGER NOT NULL REFERENCES projects (id) ON DELETE CASCADE,
    name        TEXT    NOT NULL,
    -- the benchmark job that produced it (jobs live in their own migration: no foreign key)
    job_id      TEXT,
    -- dataset, seed, grasps per sector, weights, ... as the benchmark recorded them
    config      TEXT    NOT NULL DEFAULT '{}' CHECK (json_valid(config)),
    -- wall-clock seconds the run took
    duration_s  REAL,
    partial     INTEGER NOT NULL DEFAULT 0 CHECK (partial IN (0, 1)),
    created_by  INTEGER REFERENCES users (id) ON DELETE SET NULL,
    created_at  TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX benchmark_runs_project ON benchmark_runs (project_id, id);
CREATE INDEX benchmark_runs_job ON benchmark_runs (job_id);

-- Table I: one row per method and half-angle, as the benchmark aggregated it.
CREATE TABLE benchmark_metrics (
    run_id          INTEGER NOT NULL REFERENCES benchmark_runs (id) ON DELETE CASCADE,
    method          TEXT    NOT NULL,
    alpha_deg       REAL    NOT NULL CHECK (alpha_deg > 0 AND alpha_deg <= 180),
    auc             REAL    NOT NULL,
    kept_ratio      REAL    NOT NULL CHECK (kept_ratio >= 0 AND kept_ratio <= 1),
    success_rate    REAL    NOT NULL CHECK (success_rate >= 0 AND success_rate <= 1),
    grasps          INTEGER NOT NULL CHECK (grasps >= 0),
    -- mean seconds to sample one sector's grasps
    sampling_time_s REAL,
    -- the success-over-coverage curve: [[coverage, success_rate], ...] in walk order
    curve           TEXT    NOT NULL DEFAULT '[]' CHECK (json_valid(curve)),
    PRIMARY KEY (run_id, method, alpha_deg)
);

-- Per object, method, half-angle and sector: the rows Table II sums.
CREATE TABLE benchmark_results (
    id              INTEGER PRIMARY KEY,
    run_id          INTEGER NOT NULL REFERENCES benchmark_runs (id) ON DELETE CASCADE,
    object          TEXT    NOT NULL,
    method          TEXT    NOT NULL,
    alpha_deg       REAL    NOT NULL,
    sector          INTEGER NOT NULL CHECK (sector >= 0),
    grasps          INTEGER NOT NULL CHECK (grasps >= 0),
    kept            INTEGER NOT NULL CHECK (kept >= 0),
    successes       INTEGER NOT NULL CHECK (successes >= 0),
    auc             REAL,
    sampling_time_s REAL,
    UNIQUE (run_id, object, method, alpha_deg, sector)
);
CREATE INDEX benchmark_results_breakdown ON benchmark_results (run_id, object, method);

-- A reviewer agreeing or disagreeing with one annotation; one vote per reviewer.
CREATE TABLE annotation_votes (
    annotation_id INTEGER NOT NULL REFERENCES annotations (id) ON DELETE CASCADE,
    user_id       INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    verdict       TEXT    NOT NULL CHECK (verdict IN ('agree', 'disagree')),
    created_at    TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    PRIMARY KEY (annotation_id, user_id)
);

-- The review queue: a project's sets in one state, newest first.
CREATE INDEX grasp_sets_review_queue ON grasp_sets (project_id, review_state, id);
-- Grasp-set metrics per method.
CREATE INDEX grasp_sets_method ON grasp_sets (method, id);
-- A set's grasps (idx order) are already indexed by UNIQUE (grasp_set_id, idx).
