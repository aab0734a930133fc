// Sampling methods by their stable names (the server's method registry and table
// `methods`). CAPGrasp's refinement choice is part of the method name:
// capgrasp-nr (none), capgrasp-ur, capgrasp-cr.

export type Refinement = 'none' | 'unconstrained' | 'constrained';

export interface MethodFamily {
  id: string;
  label: string;
  /** Whether the refinement choice applies (only CAPGrasp has refinement variants). */
  refinable: boolean;
}

export const METHOD_FAMILIES: MethodFamily[] = [
  { id: 'capgrasp', label: 'CAPGrasp (cone-conditioned)', refinable: true },
  { id: 'graspnet-filter', label: 'GraspNet-style CVAE, out-of-cone discarded', refinable: false },
  { id: 'gonet-discrete', label: 'GoNet-style discrete approach bins', refinable: false },
  { id: 'antipodal', label: 'Geometric antipodal (GPD style)', refinable: false },
];

export const REFINEMENTS: [Refinement, string][] = [
  ['constrained', 'constrained (stays in cone)'],
  ['unconstrained', 'unconstrained'],
  ['none', 'none'],
];

export function methodName(family: string, refinement: Refinement): string {
  if (family !== 'capgrasp') return family;
  return refinement === 'constrained' ? 'capgrasp-cr' : refinement === 'unconstrained' ? 'capgrasp-ur' : 'capgrasp-nr';
}
