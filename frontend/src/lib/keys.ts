// Keyboard shortcuts of the workbench as a pure mapping, so they are testable and listed
// in one place (the help overlay reads SHORTCUTS).

export type Action =
  | { kind: 'label'; label: 'good' | 'bad' | 'unsure' }
  | { kind: 'step'; delta: number }
  | { kind: 'undo' }
  | { kind: 'redo' }
  | { kind: 'reset-view' }
  | { kind: 'deselect' };

export interface KeyLike {
  key: string;
  ctrlKey?: boolean;
  metaKey?: boolean;
  shiftKey?: boolean;
  altKey?: boolean;
  /** Tag name of the event target; typing in a field must not trigger shortcuts. */
  targetTag?: string;
}

export const SHORTCUTS: [string, string][] = [
  ['g / b / u', 'label the selected grasp good / bad / unsure'],
  ['← → (or ↑ ↓)', 'previous / next grasp'],
  ['Ctrl+Z', 'undo (annotations, cone edits)'],
  ['Ctrl+Shift+Z or Ctrl+Y', 'redo'],
  ['r', 'reset the view'],
  ['Esc', 'clear the selection'],
];

export function actionFor(e: KeyLike): Action | null {
  const tag = (e.targetTag ?? '').toUpperCase();
  const typing = tag === 'INPUT' || tag === 'TEXTAREA' || tag === 'SELECT';
  const mod = !!(e.ctrlKey || e.metaKey);
  const k = e.key.length === 1 ? e.key.toLowerCase() : e.key;
  if (mod && !e.altKey) {
    if (typing) return null; // let fields keep their own undo
    if (k === 'z') return e.shiftKey ? { kind: 'redo' } : { kind: 'undo' };
    if (k === 'y') return { kind: 'redo' };
    return null;
  }
  if (typing || e.altKey || mod) return null;
  switch (k) {
    case 'g': return { kind: 'label', label: 'good' };
    case 'b': return { kind: 'label', label: 'bad' };
    case 'u': return { kind: 'label', label: 'unsure' };
    case 'ArrowRight': case 'ArrowDown': return { kind: 'step', delta: 1 };
    case 'ArrowLeft': case 'ArrowUp': return { kind: 'step', delta: -1 };
    case 'r': return { kind: 'reset-view' };
    case 'Escape': return { kind: 'deselect' };
    default: return null;
  }
}
