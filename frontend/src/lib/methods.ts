// Sampling methods as the server names them (table `methods`). CAPGrasp's refinement
// choice is part of the method name: capgrasp (none), capgrasp-ur, capgrasp-cr.

export type Refinement = 'none' | 'unconstrained' | 'constrained';

export interface MethodFamily {
  id: string;
  label: string;
  /** Whether the refinement choice applies (only CAPGrasp has refinement variants). */
  refinable: boolean;
}

export const METHOD_FAMILIES: MethodFamily[] = [
  { id: 'capgrasp', label: 'CAPGrasp (cone-conditioned)', refinable: true },
  { id: 'graspnet-filter', label: 'GraspNet, out-of-cone discarded', refinable: false },
  { id: 'graspnet', label: 'GraspNet (unconstrained)', refinable: false },
  { id: 'analytic', label: 'Analytic antipodal', refinable: false },
];

export const REFINEMENTS: [Refinement, string][] = [
  ['constrained', 'constrained (stays in cone)'],
  ['unconstrained', 'unconstrained'],
  ['none', 'none'],
];

export function methodName(family: string, refinement: Refinement): string {
  if (family !== 'capgrasp') return family;
  return refinement === 'constrained' ? 'capgrasp-cr' : refinement === 'unconstrained' ? 'capgrasp-ur' : 'capgrasp';
}
