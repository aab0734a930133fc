-- A grasp set keeps the cone it was sampled for: a snapshot of the axis (object frame,
-- unit length) and half-angle, independent of later edits to or deletion of the
-- constraint it may refer to. In-cone flags of its grasps and the dashboards' alpha
-- are read from it. NULL for sets made without a cone (hand-placed, imported).
ALTER TABLE grasp_sets ADD COLUMN cone_axis_x REAL;
ALTER TABLE grasp_sets ADD COLUMN cone_axis_y REAL;
ALTER TABLE grasp_sets ADD COLUMN cone_axis_z REAL;
ALTER TABLE grasp_sets ADD COLUMN cone_half_angle_deg REAL
    CHECK (cone_half_angle_deg IS NULL OR (cone_half_angle_deg > 0 AND cone_half_angle_deg <= 180));

-- Existing sets: the cone their producer recorded in params (sample and refine jobs
-- write params.cone), else their constraint as it stands now.
UPDATE grasp_sets SET
    cone_axis_x = json_extract(params, '$.cone.axis[0]'),
    cone_axis_y = json_extract(params, '$.cone.axis[1]'),
    cone_axis_z = json_extract(params, '$.cone.axis[2]'),
    cone_half_angle_deg = json_extract(params, '$.cone.half_angle_deg')
WHERE json_type(params, '$.cone.half_angle_deg') IN ('real', 'integer')
  AND json_extract(params, '$.cone.half_angle_deg') > 0
  AND json_extract(params, '$.cone.half_angle_deg') <= 180
  AND json_type(params, '$.cone.axis[0]') IN ('real', 'integer')
  AND json_type(params, '$.cone.axis[1]') IN ('real', 'integer')
  AND json_type(params, '$.cone.axis[2]') IN ('real', 'integer');

UPDATE grasp_sets SET
    cone_axis_x = (SELECT c.axis_x FROM constraints c WHERE c.id = grasp_sets.constraint_id),
    cone_axis_y = (SELECT c.axis_y FROM constraints c WHERE c.id = grasp_sets.constraint_id),
    cone_axis_z = (SELECT c.axis_z FROM constraints c WHERE c.id = grasp_sets.constraint_id),
    cone_half_angle_deg = (SELECT c.half_angle_deg FROM constraints c WHERE c.id = grasp_sets.constraint_id)
WHERE cone_half_angle_deg IS NULL AND constraint_id IS NOT NULL;

-- The methods dashboard groups sets by method and their cone's half-angle.
CREATE INDEX grasp_sets_method_alpha ON grasp_sets (method, cone_half_angle_deg);
