// `voxray view`: the page served by python/voxray/viewer/server.py.
import { App } from "./app";
import { HttpTransport } from "./transport";

const token = new URLSearchParams(location.search).get("token");
const root = document.getElementById("vx-root") ?? document.body;
const app = new App(root, new HttpTransport(new URL(".", location.href).href, token));
(window as unknown as { __voxray: App }).__voxray = app;
void app.start();
