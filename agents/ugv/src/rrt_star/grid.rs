//! A uniform grid over the bounds for the geometric mode's neighbour queries.

pub(super) struct NodeGrid {
    pub(super) origin: [f64; 2],
    pub(super) cell: f64,
    pub(super) nx: usize,
    pub(super) ny: usize,
    pub(super) cells: Vec<Vec<u32>>,
}

impl NodeGrid {
    pub(super) fn new(min: [f64; 2], max: [f64; 2], cell: f64) -> Self {
        // at most 1024 × 1024 cells whatever the bounds
        let cell = cell.max((max[0] - min[0]).max(max[1] - min[1]) / 1024.0);
        let nx = (((max[0] - min[0]) / cell).ceil() as usize).clamp(1, 1024);
        let ny = (((max[1] - min[1]) / cell).ceil() as usize).clamp(1, 1024);
        Self {
            origin: min,
            cell,
            nx,
            ny,
            cells: vec![Vec::new(); nx * ny],
        }
    }
    pub(super) fn idx(&self, p: [f64; 2]) -> (usize, usize) {
        let x = ((p[0] - self.origin[0]) / self.cell).floor().max(0.0) as usize;
        let y = ((p[1] - self.origin[1]) / self.cell).floor().max(0.0) as usize;
        (x.min(self.nx - 1), y.min(self.ny - 1))
    }
    pub(super) fn insert(&mut self, p: [f64; 2], id: u32) {
        let (x, y) = self.idx(p);
        self.cells[y * self.nx + x].push(id);
    }
    /// Visits the nodes in the cells of ring `r` around `p`'s cell.
    pub(super) fn ring(&self, p: [f64; 2], r: usize, mut f: impl FnMut(u32)) {
        let (cx, cy) = self.idx(p);
        let (cx, cy, r) = (cx as isize, cy as isize, r as isize);
        for y in (cy - r)..=(cy + r) {
            if y < 0 || y >= self.ny as isize {
                continue;
            }
            for x in (cx - r)..=(cx + r) {
                if x < 0 || x >= self.nx as isize {
                    continue;
                }
                if (y - cy).abs() != r && (x - cx).abs() != r {
                    continue;
                }
                for &id in &self.cells[y as usize * self.nx + x as usize] {
                    f(id);
                }
            }
        }
    }
}
