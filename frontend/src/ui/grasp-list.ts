// The grasp list: a sortable table of the shown grasps (number, rank, raw score, cone
// angle, simulated outcome, label), linked both ways with the 3-D view: a row click
// selects the grasp there, hovering a row outlines it, and a selection made in 3-D
// marks and scrolls to its row. Filters by label and by simulated outcome.

import { sortGrasps, type GraspView, type Label, type SortKey } from '../lib/grasps';
import { human } from '../lib/sets';
import { clear, fmt, h } from './dom';

export interface GraspListFilter {
  label?: Label | 'none';
  sim?: 'held' | 'failed' | 'none';
}

export interface GraspListHost {
  /** A row was clicked (or chosen with Enter). */
  select(i: number): void;
  /** The pointer is over a row (null: it left the table). */
  hover(i: number | null): void;
  /** The label or outcome filter changed. */
  filterChanged(f: GraspListFilter): void;
}

const COLUMNS: [SortKey, string, string][] = [
  ['idx', '#', "the grasp's number in its set, as on the dashboards"],
  ['rank', 'rank', "rank of the score within the set: 1 best, 0 worst"],
  ['score', 'raw', "the method's raw score, on its own scale"],
  ['angle', 'cone°', 'angle between the approach and the cone axis'],
  ['sim', 'sim', 'simulated outcome'],
  ['label', 'label', 'latest annotation'],
];

export class GraspList {
  readonly element: HTMLElement;
  private readonly body = h('tbody', {});
  private readonly head = h('tr', {});
  private readonly labelFilter = h('select', { id: 'list-label-filter', testid: 'list-label-filter' },
    h('option', { value: '' }, 'any label'), h('option', { value: 'good' }, 'good'), h('option', { value: 'bad' }, 'bad'),
    h('option', { value: 'unsure' }, 'unsure'), h('option', { value: 'none' }, 'unlabelled'));
  private readonly simFilter = h('select', { id: 'list-sim-filter', testid: 'list-sim-filter' },
    h('option', { value: '' }, 'any outcome'), h('option', { value: 'held' }, 'held'), h('option', { value: 'failed' }, 'failed'),
    h('option', { value: 'none' }, 'not simulated'));
  private sortKey: SortKey = 'rank';
  private desc = true;
  private grasps: readonly GraspView[] = [];
  private rows: readonly number[] = [];
  private angleOf: (i: number) => number | null = () => null;
  private selected: number | null = null;
  private readonly rowOf = new Map<number, HTMLTableRowElement>();

  constructor(private readonly host: GraspListHost) {
    for (const [key, label, title] of COLUMNS) {
      const th = h('th', { scope: 'col', title, tabindex: 0, 'aria-sort': 'none', 'data-key': key }, label);
      const sort = () => {
        if (this.sortKey === key) this.desc = !this.desc;
        else { this.sortKey = key; this.desc = key !== 'idx' && key !== 'angle'; }
        this.render();
      };
      th.addEventListener('click', sort);
      th.addEventListener('keydown', (e) => { if ((e as KeyboardEvent).key === 'Enter' || (e as KeyboardEvent).key === ' ') { e.preventDefault(); sort(); } });
      this.head.append(th);
    }
    const changed = () => this.host.filterChanged({
      ...(this.labelFilter.value ? { label: this.labelFilter.value as Label | 'none' } : {}),
      ...(this.simFilter.value ? { sim: this.simFilter.value as 'held' | 'failed' | 'none' } : {}),
    });
    this.labelFilter.addEventListener('change', changed);
    this.simFilter.addEventListener('change', changed);
    const table = h('table', { class: 'grasp-table', testid: 'grasp-table' }, h('thead', {}, this.head), this.body);
    table.addEventListener('mouseleave', () => this.host.hover(null));
    this.element = h('div', {},
      h('div', { class: 'row' },
        h('label', { for: 'list-label-filter', class: 'small' }, 'Label'), this.labelFilter,
        h('label', { for: 'list-sim-filter', class: 'small' }, 'Outcome'), this.simFilter),
      h('div', { class: 'table-scroll' }, table));
  }

  /** Show `rows` (indices into `grasps`, the filtered ones). */
  update(grasps: readonly GraspView[], rows: readonly number[], angleOf: (i: number) => number | null, selected: number | null): void {
    this.grasps = grasps; this.rows = rows; this.angleOf = angleOf; this.selected = selected;
    this.render();
  }

  /** Mark the selected row and bring it into view (a selection made in 3-D). */
  setSelected(i: number | null): void {
    if (this.selected !== null) this.rowOf.get(this.selected)?.classList.remove('sel');
    this.selected = i;
    const tr = i === null ? undefined : this.rowOf.get(i);
    if (tr) {
      tr.classList.add('sel');
      tr.scrollIntoView({ block: 'nearest' });
    }
    for (const r of this.rowOf.values()) r.setAttribute('aria-selected', String(r.classList.contains('sel')));
  }

  private render(): void {
    for (const th of this.head.children) {
      const key = (th as HTMLElement).dataset.key;
      th.setAttribute('aria-sort', key === this.sortKey ? (this.desc ? 'descending' : 'ascending') : 'none');
      th.classList.toggle('sorted', key === this.sortKey);
    }
    clear(this.body);
    this.rowOf.clear();
    const order = sortGrasps(this.grasps, this.rows, this.sortKey, this.desc, this.angleOf);
    for (const i of order) {
      const g = this.grasps[i];
      const angle = this.angleOf(i);
      const sim = g.simSuccess === true ? 'held' : g.simSuccess === false ? 'failed' : '–';
      const tr = h('tr', { testid: 'grasp-row', 'data-index': i, 'data-id': String(g.id), tabindex: 0, 'aria-selected': 'false' },
        h('td', {}, String(g.idx ?? i)),
        h('td', {}, g.rank === null || g.rank === undefined ? '–' : fmt(g.rank, 2)),
        h('td', {}, human(g.score, 3)),
        h('td', {}, angle === null ? '–' : fmt(angle, 1)),
        h('td', { class: g.simSuccess === true ? 'ok' : g.simSuccess === false ? 'bad' : 'muted' }, sim),
        h('td', {}, g.label ? h('span', { class: `tag ${g.label}` }, g.label) : ''));
      tr.addEventListener('click', () => this.host.select(i));
      tr.addEventListener('keydown', (e) => { if ((e as KeyboardEvent).key === 'Enter') this.host.select(i); });
      tr.addEventListener('mouseenter', () => this.host.hover(i));
      tr.addEventListener('focus', () => this.host.hover(i));
      this.rowOf.set(i, tr);
      this.body.append(tr);
    }
    if (!order.length) this.body.append(h('tr', {}, h('td', { colspan: COLUMNS.length, class: 'muted' }, this.grasps.length ? 'No grasp passes the filters.' : 'No grasps loaded.')));
    this.setSelected(this.selected);
  }
}
