// Undo / redo of user edits (annotations, cone edits). Each command knows how to apply
// and revert itself; both may be async because they go through the REST API. A failed
// apply or revert leaves the stacks as they were, so the history never lies.

export interface Command {
  label: string;
  apply(): Promise<void> | void;
  revert(): Promise<void> | void;
}

export class UndoStack {
  private done: Command[] = [];
  private undone: Command[] = [];
  private busy = false;
  constructor(private readonly limit = 200, private readonly onChange: () => void = () => {}) {}

  get canUndo(): boolean { return this.done.length > 0 && !this.busy; }
  get canRedo(): boolean { return this.undone.length > 0 && !this.busy; }
  get undoLabel(): string | undefined { return this.done.at(-1)?.label; }
  get redoLabel(): string | undefined { return this.undone.at(-1)?.label; }

  /** Apply a new command and record it; clears the redo history. */
  async run(cmd: Command): Promise<void> {
    await this.guard(async () => {
      await cmd.apply();
      this.done.push(cmd);
      if (this.done.length > this.limit) this.done.shift();
      this.undone = [];
    });
  }

  /** Record a command whose effect already happened (e.g. a finished gizmo drag). */
  record(cmd: Command): void {
    this.done.push(cmd);
    if (this.done.length > this.limit) this.done.shift();
    this.undone = [];
    this.onChange();
  }

  async undo(): Promise<string | undefined> {
    const cmd = this.done.at(-1);
    if (!cmd || this.busy) return undefined;
    await this.guard(async () => {
      await cmd.revert();
      this.done.pop();
      this.undone.push(cmd);
    });
    return cmd.label;
  }

  async redo(): Promise<string | undefined> {
    const cmd = this.undone.at(-1);
    if (!cmd || this.busy) return undefined;
    await this.guard(async () => {
      await cmd.apply();
      this.undone.pop();
      this.done.push(cmd);
    });
    return cmd.label;
  }

  clear(): void {
    this.done = [];
    this.undone = [];
    this.onChange();
  }

  private async guard(f: () => Promise<void>): Promise<void> {
    this.busy = true;
    try {
      await f();
    } finally {
      this.busy = false;
      this.onChange();
    }
  }
}
