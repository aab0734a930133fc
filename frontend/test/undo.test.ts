import { describe, expect, it } from 'vitest';
import { UndoStack } from '../src/lib/undo';
import { actionFor } from '../src/lib/keys';

describe('UndoStack', () => {
  it('undoes and redoes in order and clears redo on a new edit', async () => {
    let value = 0;
    const set = (from: number, to: number) => ({ label: `set ${to}`, apply: () => { value = to; }, revert: () => { value = from; } });
    const s = new UndoStack();
    await s.run(set(0, 1));
    await s.run(set(1, 2));
    expect(value).toBe(2);
    expect(await s.undo()).toBe('set 2');
    expect(value).toBe(1);
    expect(await s.redo()).toBe('set 2');
    expect(value).toBe(2);
    await s.undo();
    await s.run(set(1, 5));
    expect(s.canRedo).toBe(false);
    await s.undo();
    await s.undo();
    expect(value).toBe(0);
    expect(await s.undo()).toBeUndefined();
  });

  it('keeps history unchanged when a revert fails', async () => {
    const s = new UndoStack();
    await s.run({ label: 'x', apply: () => {}, revert: async () => { throw new Error('server said no'); } });
    await expect(s.undo()).rejects.toThrow('server said no');
    expect(s.canUndo).toBe(true);
    expect(s.undoLabel).toBe('x');
  });

  it('drops the oldest entries past its limit', async () => {
    const s = new UndoStack(2);
    for (let i = 0; i < 5; i++) s.record({ label: String(i), apply: () => {}, revert: () => {} });
    expect(await s.undo()).toBe('4');
    expect(await s.undo()).toBe('3');
    expect(await s.undo()).toBeUndefined();
  });
});

describe('shortcuts', () => {
  it('maps g/b/u, arrows and undo/redo', () => {
    expect(actionFor({ key: 'g' })).toEqual({ kind: 'label', label: 'good' });
    expect(actionFor({ key: 'B' })).toEqual({ kind: 'label', label: 'bad' });
    expect(actionFor({ key: 'ArrowRight' })).toEqual({ kind: 'step', delta: 1 });
    expect(actionFor({ key: 'ArrowLeft' })).toEqual({ kind: 'step', delta: -1 });
    expect(actionFor({ key: 'z', ctrlKey: true })).toEqual({ kind: 'undo' });
    expect(actionFor({ key: 'Z', ctrlKey: true, shiftKey: true })).toEqual({ kind: 'redo' });
    expect(actionFor({ key: 'z', metaKey: true, shiftKey: true })).toEqual({ kind: 'redo' });
  });
  it('stays out of text fields', () => {
    expect(actionFor({ key: 'g', targetTag: 'input' })).toBeNull();
    expect(actionFor({ key: 'z', ctrlKey: true, targetTag: 'TEXTAREA' })).toBeNull();
    expect(actionFor({ key: 'x' })).toBeNull();
  });
});
