//! The one way a symmetric system is assembled here: its upper triangle's pattern from
//! triplets naming where each value comes from, with a symbolic LDLᵀ to refactorise.

use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};

/// A symmetric matrix (upper triangle, CSC) whose values are sums over sources, and its
/// factorisation with the AMD order computed once (QDLDL without regularisation: the pivot
/// signs show the inertia).
pub(crate) struct SymmetricSystem<S> {
    pub matrix: CscMatrix<f64>,
    /// Per source, the index of the value it adds to.
    pub sources: Vec<(usize, S)>,
    pub factor: QDLDLFactorisation<f64>,
    all_entries: Vec<usize>,
    /// The values `factor` holds and what their factorisation returned: the same values again
    /// (an SQP step's second-order correction on the step's own set and shift) are not
    /// factorised twice.
    factored: Option<(Vec<f64>, Option<usize>)>,
}

impl<S: Copy> SymmetricSystem<S> {
    /// From `(row, column, source)` triplets with row ≤ column; the same position may come
    /// from several sources.
    pub fn new(dim: usize, mut triplets: Vec<(usize, usize, S)>) -> Result<Self, String> {
        triplets.sort_by_key(|&(r, c, _)| (c, r));
        let mut colptr = vec![0usize; dim + 1];
        let mut rowval = Vec::new();
        let mut sources = Vec::with_capacity(triplets.len());
        let mut last: Option<(usize, usize)> = None;
        for &(r, c, source) in &triplets {
            if last != Some((r, c)) {
                rowval.push(r);
                colptr[c + 1] += 1;
                last = Some((r, c));
            }
            sources.push((rowval.len() - 1, source));
        }
        for c in 0..dim {
            colptr[c + 1] += colptr[c];
        }
        let nnz = rowval.len();
        let matrix = CscMatrix::new(dim, dim, colptr, rowval, vec![1.0; nnz]);
        let settings = QDLDLSettingsBuilder::<f64>::default()
            .regularize_enable(false)
            .logical(true)
            .build()
            .map_err(|e| format!("factorisation settings: {e}"))?;
        let factor = QDLDLFactorisation::new(&matrix, Some(settings)).map_err(|e| format!("KKT pattern: {e}"))?;
        Ok(Self { matrix, sources, factor, all_entries: (0..nnz).collect(), factored: None })
    }

    /// Factorises the values in `matrix`: the number of positive pivots, or `None` when a
    /// pivot is zero or not finite.
    pub fn factorise(&mut self) -> Option<usize> {
        if let Some((values, positive)) = &self.factored
            && *values == self.matrix.nzval
        {
            return *positive;
        }
        self.factor.update_values(&self.all_entries, &self.matrix.nzval);
        let positive = match self.factor.refactor() {
            Ok(()) => self.factor.D.iter().all(|d| *d != 0.0 && d.is_finite()).then(|| self.factor.positive_inertia()),
            Err(_) => None,
        };
        match &mut self.factored {
            Some((values, last)) => {
                values.copy_from_slice(&self.matrix.nzval);
                *last = positive;
            }
            None => self.factored = Some((self.matrix.nzval.clone(), positive)),
        }
        positive
    }
}
