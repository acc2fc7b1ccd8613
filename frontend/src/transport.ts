// The two ways to the engine: HTTP to `voxray view`'s server, and a Jupyter widget's model.
import type { Frame, FrameMeta, Loaded, SceneSpec, Transport } from "./types";

async function errorOf(res: Response): Promise<Error> {
  let message = `${res.status} ${res.statusText}`;
  try {
    const body = await res.json();
    if (body && typeof body.error === "string") message = body.error;
  } catch {
    /* not JSON */
  }
  return new Error(message);
}

export class HttpTransport implements Transport {
  private readonly headers: Record<string, string>;
  private readonly client = Math.random().toString(36).slice(2);

  constructor(private readonly base: string, token: string | null) {
    this.headers = { "Content-Type": "application/json" };
    if (token) this.headers["X-Voxray-Token"] = token;
  }

  async session(): Promise<Loaded> {
    const res = await fetch(`${this.base}api/session`, { headers: this.headers, cache: "no-store" });
    if (!res.ok) throw await errorOf(res);
    return (await res.json()) as Loaded;
  }

  async render(scene: SceneSpec, quality: "full" | "fast", seq: number, signal?: AbortSignal): Promise<Frame | null> {
    const res = await fetch(`${this.base}api/render`, {
      method: "POST",
      headers: this.headers,
      body: JSON.stringify({ scene, quality, seq, client: this.client }),
      signal,
    });
    if (res.status === 409) return null;
    if (!res.ok) throw await errorOf(res);
    const meta = JSON.parse(res.headers.get("X-Voxray-Meta") || "{}") as FrameMeta;
    return { blob: await res.blob(), meta };
  }

  async loadScene(text: string, format: "json" | "toml", source: string): Promise<Loaded> {
    const res = await fetch(`${this.base}api/scene`, {
      method: "POST",
      headers: this.headers,
      body: JSON.stringify({ text, format, source }),
    });
    if (!res.ok) throw await errorOf(res);
    return (await res.json()) as Loaded;
  }
}

/** The subset of anywidget's model that the viewer uses. */
export interface WidgetModel {
  get(name: string): unknown;
  set(name: string, value: unknown): void;
  save_changes(): void;
  send(content: unknown, callbacks?: unknown, buffers?: ArrayBuffer[] | ArrayBufferView[]): void;
  on(event: string, cb: (...args: any[]) => void): void;
  off(event?: string | null, cb?: ((...args: any[]) => void) | null): void;
}

interface Pending {
  resolve: (v: any) => void;
  reject: (e: Error) => void;
  kind: string;
}

export class WidgetTransport implements Transport {
  private next = 1;
  private readonly pending = new Map<number, Pending>();
  private readonly listener: (msg: any, buffers: (ArrayBuffer | DataView)[]) => void;

  constructor(private readonly model: WidgetModel) {
    this.listener = (msg, buffers) => this.receive(msg, buffers);
    model.on("msg:custom", this.listener);
  }

  dispose(): void {
    this.model.off("msg:custom", this.listener);
    for (const p of this.pending.values()) p.reject(new Error("the widget was closed"));
    this.pending.clear();
  }

  private receive(msg: any, buffers: (ArrayBuffer | DataView)[]): void {
    if (!msg || typeof msg.id !== "number") return;
    const p = this.pending.get(msg.id);
    if (!p) return;
    this.pending.delete(msg.id);
    if (msg.type === "error") {
      p.reject(new Error(String(msg.error)));
    } else if (msg.type === "frame") {
      const buf = buffers && buffers[0];
      const bytes =
        buf instanceof DataView ? new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength) : new Uint8Array(buf);
      p.resolve({ blob: new Blob([bytes.slice()], { type: String(msg.mime) }), meta: msg.meta as FrameMeta });
    } else {
      p.resolve(msg);
    }
  }

  private request<T>(kind: string, content: Record<string, unknown>): Promise<T> {
    const id = this.next++;
    return new Promise<T>((resolve, reject) => {
      this.pending.set(id, { resolve, reject, kind });
      this.model.send({ ...content, type: kind, id });
    });
  }

  session(): Promise<Loaded> {
    return this.request<Loaded>("session", {});
  }

  render(scene: SceneSpec, quality: "full" | "fast", seq: number): Promise<Frame | null> {
    // The kernel renders only the newest request: older ones are answered here, as superseded.
    for (const [id, p] of this.pending) {
      if (p.kind === "render") {
        this.pending.delete(id);
        p.resolve(null);
      }
    }
    return this.request<Frame | null>("render", { scene, quality, seq });
  }

  loadScene(text: string, format: "json" | "toml", source: string): Promise<Loaded> {
    return this.request<Loaded>("scene", { text, format, source });
  }
}
