import { defineConfig } from 'vitest/config';

// The server serves `dist/` at `/`; during `npm run dev` API calls are proxied to a
// locally running `capgrasp serve` (CAPGRASP_DEV_API, default http://127.0.0.1:8080).
const api = process.env.CAPGRASP_DEV_API ?? 'http://127.0.0.1:8080';

export default defineConfig({
  base: '/',
  build: {
    outDir: 'dist',
    emptyOutDir: true,
    sourcemap: true,
    chunkSizeWarningLimit: 1200,
  },
  worker: { format: 'es' },
  server: { proxy: { '/api': { target: api, changeOrigin: false } } },
  test: {
    include: ['test/**/*.test.ts'],
    benchmark: { include: ['test/**/*.bench.ts'] },
    environment: 'node',
  },
});
