// Validates a glTF file with the Khronos glTF-Validator (npm package gltf-validator):
//   node validate_gltf.js VALIDATOR_MODULE_DIR FILE
// prints the report's issue counts and messages as JSON; exit 0 valid, 1 errors, 2 could not run.
const fs = require('fs');
let validator;
try {
  validator = require(process.argv[2]);
} catch (e) {
  console.error('cannot load gltf-validator from ' + process.argv[2] + ': ' + e.message);
  process.exit(2);
}
const data = new Uint8Array(fs.readFileSync(process.argv[3]));
validator.validateBytes(data, {maxIssues: 50}).then((report) => {
  console.log(JSON.stringify({issues: report.issues, info: report.info}));
  process.exit(report.issues.numErrors > 0 ? 1 : 0);
}).catch((e) => {
  console.error('validation failed: ' + e);
  process.exit(2);
});
