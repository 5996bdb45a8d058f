"""The Ranking tab: the regularisation path, the ranked features and the tools acting on them."""
