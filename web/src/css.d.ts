// Vite imports CSS files for their side effect (bundled into assets/console.css).
declare module "*.css";
