-- The sampling methods of `capgrasp-methods` that grasp sets can name.
INSERT OR IGNORE INTO methods (name, description) VALUES
    ('antipodal', 'Analytic antipodal sampler (baseline, needs no weights)'),
    ('capgrasp-nr', 'CAPGrasp without refinement');
