format: jb-book
root: book/intro
parts:
  - caption: The paper
    chapters:
      - file: book/formalism
      - file: book/utility
      - file: book/extension
      - file: book/optimal-actions
      - file: book/how-many-blocks
      - file: book/one-block
      - file: book/two-block
  - caption: Reading the paper
    chapters:
      - file: book/interpretations
      - file: book/recovered-figures
      - file: book/scorecard
  - caption: Beyond the paper
    chapters:
      - file: book/three-block
      - file: book/predictors
      - file: book/extension-by-similarity
      - file: book/learning
      - file: book/performance
  - caption: Using robo
    chapters:
      - file: book/explore
      - file: book/rerun
      - file: book/build
