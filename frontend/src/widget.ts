// voxray.Viewer in Jupyter (anywidget): the same app, talking to the kernel through the model.
import { App } from "./app";
import { WidgetTransport, type WidgetModel } from "./transport";
import type { SceneSpec } from "./types";

function render({ model, el }: { model: WidgetModel; el: HTMLElement }): () => void {
  const transport = new WidgetTransport(model);
  let sent = "";
  const box = document.createElement("div");
  box.className = "vx-widget";
  box.style.height = `${Number(model.get("height")) || 600}px`;
  el.append(box);
  const app = new App(box, transport, {
    onScene: (scene: SceneSpec) => {
      sent = JSON.stringify(scene);
      model.set("scene", scene);
      model.save_changes();
    },
  });
  // A scene set from Python (viewer.scene = {...}) is validated by the kernel, then shown.
  const onChange = () => {
    const scene = model.get("scene");
    const text = JSON.stringify(scene);
    if (!scene || text === sent) return;
    sent = text;
    transport.loadScene(text, "json", "python").then((loaded) => app.load(loaded)).catch((err: Error) => {
      console.error("voxray viewer:", err.message);
    });
  };
  model.on("change:scene", onChange);
  const onHeight = () => {
    box.style.height = `${Number(model.get("height")) || 600}px`;
  };
  model.on("change:height", onHeight);
  void app.start();
  return () => {
    model.off("change:scene", onChange);
    model.off("change:height", onHeight);
    transport.dispose();
  };
}

export default { render };
