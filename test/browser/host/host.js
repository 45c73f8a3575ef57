// Starts Foxglove Studio with the layouts the page's server lists at /layouts/ in memory:
// nothing is read from or written to the browser's storage, so every test starts alike.
"use strict";

class MemoryAppConfiguration {
  constructor(values) {
    this.values = new Map(Object.entries(values));
    this.listeners = new Map();
  }
  get(key) {
    return this.values.get(key);
  }
  async set(key, value) {
    this.values.set(key, value);
    for (const cb of this.listeners.get(key) ?? []) cb(value);
  }
  addChangeListener(key, cb) {
    if (!this.listeners.has(key)) this.listeners.set(key, new Set());
    this.listeners.get(key).add(cb);
  }
  removeChangeListener(key, cb) {
    this.listeners.get(key)?.delete(cb);
  }
}

class MemoryLayoutStorage {
  constructor(layouts) {
    this.layouts = new Map(layouts.map((l) => [l.id, l]));
  }
  async list() {
    return [...this.layouts.values()];
  }
  async get(_namespace, id) {
    return this.layouts.get(id);
  }
  async put(_namespace, layout) {
    this.layouts.set(layout.id, layout);
    return layout;
  }
  async delete(_namespace, id) {
    this.layouts.delete(id);
  }
  async importLayouts() {}
  async migrateUnnamespacedLayouts() {}
}

async function start() {
  await window.initI18n();
  const names = await (await fetch("/layouts/")).json();
  const layouts = [];
  for (const name of names) {
    const data = await (await fetch(`/layouts/${name}`)).json();
    const id = name.replace(/\.json$/, "");
    layouts.push({
      id, name: id, permission: "CREATOR_WRITE",
      baseline: { data, savedAt: undefined }, working: undefined, syncInfo: undefined,
    });
  }
  const config = new MemoryAppConfiguration({
    launchPreference: "web",
    "time.format": "SEC",
    "telemetry.telemetryEnabled": false,
    "telemetry.crashReportingEnabled": false,
    "updates.enabled": false,
    hideSignInPrompt: true,
    colorScheme: "light",
  });
  const app = React.createElement(window.App, {
    deepLinks: [window.location.href],
    dataSources: [new window.RemoteDataSourceFactory(),
                  new window.FoxgloveWebSocketDataSourceFactory()],
    appConfiguration: config,
    layoutStorage: new MemoryLayoutStorage(layouts),
    extensionLoaders: [],
    enableLaunchPreferenceScreen: false,
    enableGlobalCss: true,
  });
  ReactDOM.render(app, document.getElementById("root"));
}

start().catch((e) => {
  document.body.setAttribute("data-host-error", String(e));
  console.error(e);
});
