// The per-label table of a label field: colour, opacity, visibility, search by name or id.
// Edits are written to the volume's `label_overrides` (docs/scene-file.md), only where they differ
// from the colour table.
import { fromHex, h, toHex } from "./dom";
import type { EditorHost } from "./tfeditor";
import type { LabelEdit, LabelRow, VolumeInfo, VolumeSpec } from "./types";

/** The colour the engine gives an id missing from the table (LabelTable.fallback_color). */
export function fallbackColor(label: number): [number, number, number] {
  const golden = 0.618033988749895;
  let hue = (label * golden) % 1;
  if (hue < 0) hue += 1;
  hue *= 6;
  const s = 0.65;
  const v = 0.95;
  const c = v * s;
  const x = c * (1 - Math.abs((hue % 2) - 1));
  const table: [number, number, number][] = [[c, x, 0], [x, c, 0], [0, c, x], [0, x, c], [x, 0, c], [c, 0, x]];
  const [r, g, b] = table[Math.min(Math.floor(hue), 5)];
  const m = v - c;
  return [r + m, g + m, b + m];
}

interface Row {
  id: number;
  name: string;
  count: number | null;
  base: Required<LabelEdit>;
  tr: HTMLTableRowElement;
  visible: HTMLInputElement;
  color: HTMLInputElement;
  opacity: HTMLInputElement;
}

export class LabelPanel {
  readonly root: HTMLElement;
  private readonly search: HTMLInputElement;
  private readonly body: HTMLTableSectionElement;
  private readonly summary: HTMLElement;
  private spec: VolumeSpec | null = null;
  private rows: Row[] = [];

  constructor(private readonly host: EditorHost) {
    this.search = h("input", { type: "search", class: "vx-label-search", placeholder: "search labels by name or id",
      oninput: () => this.filter() });
    this.body = h("tbody");
    this.summary = h("span", { class: "vx-label-summary" });
    const all = (on: boolean) => () => {
      for (const r of this.rows) if (!r.tr.hidden) this.edit(r, "visible", on, false);
      this.host.changed(false);
    };
    this.root = h(
      "div",
      { class: "vx-labels" },
      h("div", { class: "vx-row" }, this.search,
        h("button", { type: "button", class: "vx-labels-all", onclick: all(true) }, "show"),
        h("button", { type: "button", class: "vx-labels-none", onclick: all(false) }, "hide")),
      this.summary,
      h("div", { class: "vx-label-scroll" },
        h("table", { class: "vx-label-table" },
          h("thead", {}, h("tr", {}, h("th", {}, "on"), h("th", {}, ""), h("th", {}, "id"), h("th", {}, "name"),
            h("th", {}, "voxels"), h("th", {}, "opacity"))),
          this.body)),
    );
  }

  set(spec: VolumeSpec | null, info: VolumeInfo | null, table: LabelRow[] | null): void {
    this.spec = spec;
    this.rows = [];
    this.body.replaceChildren();
    if (!spec || !table) return;
    const background = spec.label_background === undefined ? 0 : spec.label_background;
    const byId = new Map(table.map((r) => [r.id, r]));
    const counts = new Map<number, number>();
    if (info?.values) info.values.ids.forEach((id, i) => counts.set(id, info.values!.counts[i]));
    const ids = info?.values ? info.values.ids : table.map((r) => r.id);
    const defaultOpacity = spec.label_opacity ?? 1;
    for (const id of ids) {
      if (id === background) continue;
      const t = byId.get(id);
      const base: Required<LabelEdit> = t
        ? { color: t.color, opacity: t.opacity, visible: t.visible }
        : { color: fallbackColor(id), opacity: defaultOpacity, visible: true };
      const row: Row = {
        id, name: t?.name || (t ? "" : "(not in the table)"), count: counts.get(id) ?? null, base,
        tr: h("tr", { "data-label-id": id }),
        visible: h("input", { type: "checkbox", class: "vx-label-visible", title: "visible" }),
        color: h("input", { type: "color", class: "vx-label-color" }),
        opacity: h("input", { type: "range", class: "vx-label-opacity", min: 0, max: 1, step: 0.01 }),
      };
      row.visible.addEventListener("change", () => this.edit(row, "visible", row.visible.checked));
      row.color.addEventListener("input", () => this.edit(row, "color", fromHex(row.color.value)));
      row.opacity.addEventListener("input", () => this.edit(row, "opacity", parseFloat(row.opacity.value), true));
      row.opacity.addEventListener("change", () => this.host.setInteracting(false));
      row.tr.append(
        h("td", {}, row.visible), h("td", {}, row.color), h("td", { class: "vx-num" }, String(id)),
        h("td", { class: "vx-label-name" }, row.name),
        h("td", { class: "vx-num" }, row.count === null ? "" : String(row.count)), h("td", {}, row.opacity),
      );
      this.rows.push(row);
      this.body.append(row.tr);
    }
    this.sync();
    this.filter();
  }

  /** The current value of a label (override, else the table's). */
  private value(row: Row): Required<LabelEdit> {
    const o = this.spec?.label_overrides?.[String(row.id)] ?? {};
    return { color: o.color ?? row.base.color, opacity: o.opacity ?? row.base.opacity, visible: o.visible ?? row.base.visible };
  }

  sync(): void {
    for (const row of this.rows) {
      const v = this.value(row);
      row.visible.checked = v.visible;
      row.color.value = toHex(v.color);
      row.opacity.value = String(v.opacity);
      row.tr.classList.toggle("vx-off", !v.visible);
    }
    const shown = this.rows.filter((r) => this.value(r).visible).length;
    this.summary.textContent = `${this.rows.length} labels in the volume, ${shown} shown`;
  }

  private edit<K extends keyof LabelEdit>(row: Row, key: K, value: Required<LabelEdit>[K], interactive = false): void {
    if (!this.spec) return;
    const all = (this.spec.label_overrides ??= {});
    const o: LabelEdit = (all[String(row.id)] ??= {});
    const same = key === "color"
      ? (value as number[]).every((c, i) => Math.abs(c - (row.base.color as number[])[i]) < 0.5 / 255)
      : value === row.base[key];
    if (same) delete o[key];
    else o[key] = value;
    if (Object.keys(o).length === 0) delete all[String(row.id)];
    if (Object.keys(all).length === 0) delete this.spec.label_overrides;
    this.sync();
    if (interactive) this.host.setInteracting(true);
    this.host.changed(interactive);
  }

  private filter(): void {
    const q = this.search.value.trim().toLowerCase();
    for (const r of this.rows) {
      r.tr.hidden = q !== "" && !r.name.toLowerCase().includes(q) && String(r.id) !== q;
    }
  }

  /** For tests: the row of a label id, or of the first name containing `name`. */
  row(which: number | string): HTMLTableRowElement | null {
    const r = this.rows.find((x) => (typeof which === "number" ? x.id === which : x.name.toLowerCase().includes(which.toLowerCase())));
    return r ? r.tr : null;
  }
}

