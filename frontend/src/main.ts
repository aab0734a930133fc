import './style.css';
import { Api, ApiError } from './lib/api';
import { showLogin } from './ui/login';
import { Workbench } from './ui/workbench';
import { h } from './ui/dom';

const root = document.getElementById('app')!;
const api = new Api();
// `?embed` shows the 3-D view alone (the review page embeds a set this way).
if (new URLSearchParams(location.search).has('embed')) document.body.classList.add('embed');

async function start(): Promise<void> {
  let user;
  try {
    user = await api.me();
  } catch (e) {
    const msg = e instanceof ApiError ? e.message : String(e);
    root.replaceChildren(h('div', { class: 'login' }, h('div', { class: 'error', role: 'alert' }, `The capgrasp server did not answer: ${msg}`)));
    return;
  }
  if (!user) showLogin(root, api, (u) => new Workbench(root, api, u, () => start()));
  else new Workbench(root, api, user, () => start());
}

void start();
