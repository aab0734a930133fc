// Sign-in form. The server keeps the session in an HttpOnly cookie and hands out a
// CSRF token that the API client sends back on every write.

import { ApiError, type Api, type User } from '../lib/api';
import { h } from './dom';

export function showLogin(root: HTMLElement, api: Api, onDone: (u: User) => void, notice?: string): void {
  const user = h('input', { type: 'text', name: 'username', autocomplete: 'username', required: true, testid: 'login-username' });
  const pass = h('input', { type: 'password', name: 'password', autocomplete: 'current-password', required: true, testid: 'login-password' });
  const err = h('div', { class: 'error', testid: 'login-error', role: 'alert' });
  err.hidden = !notice;
  if (notice) err.textContent = notice;
  const submit = h('button', { class: 'primary', type: 'submit', testid: 'login-submit' }, 'Sign in');
  const form = h('form', {},
    h('h1', {}, 'capgrasp'),
    h('div', { class: 'muted' }, 'Sign in to the grasp workbench.'),
    h('label', {}, 'User name', user),
    h('label', {}, 'Password', pass),
    submit,
    err,
  );
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    submit.disabled = true;
    err.hidden = true;
    try {
      const u = await api.login(user.value.trim(), pass.value);
      onDone(u);
    } catch (e2) {
      err.textContent = e2 instanceof ApiError && e2.status === 401 ? 'Wrong user name or password.' : (e2 as Error).message;
      err.hidden = false;
    } finally {
      submit.disabled = false;
    }
  });
  root.replaceChildren(h('div', { class: 'login' }, form));
  user.focus();
}
