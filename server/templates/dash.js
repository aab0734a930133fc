// The one script of the dashboards: PNG downloads of the server-drawn SVG plots.
// Everything else works without JavaScript.
document.addEventListener('click', (event) => {
  const button = event.target.closest('button.png');
  if (!button) return;
  const svg = document.querySelector(`svg[data-testid="${button.dataset.plot}"]`);
  if (!svg) return;
  const xml = new XMLSerializer().serializeToString(svg);
  const image = new Image();
  image.onload = () => {
    const scale = 2;
    const box = svg.viewBox.baseVal;
    const canvas = document.createElement('canvas');
    canvas.width = box.width * scale;
    canvas.height = box.height * scale;
    const ctx = canvas.getContext('2d');
    ctx.scale(scale, scale);
    ctx.drawImage(image, 0, 0, box.width, box.height);
    canvas.toBlob((blob) => {
      const a = document.createElement('a');
      a.href = URL.createObjectURL(blob);
      a.download = `${button.dataset.plot}.png`;
      a.click();
      setTimeout(() => URL.revokeObjectURL(a.href), 1000);
    }, 'image/png');
  };
  image.src = `data:image/svg+xml;charset=utf-8,${encodeURIComponent(xml)}`;
});
