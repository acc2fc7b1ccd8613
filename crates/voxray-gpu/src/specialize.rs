//! Specialised shader modules: a pipeline's module with its pipeline constants applied and every
//! branch they decide folded away, before the driver sees it.
//!
//! The ray caster is one module per texel kind, specialised per pipeline by `override` constants
//! (shaders/specialize.wgsl: the blend mode, the interpolation, shading, ...). wgpu sets those and
//! drops the functions the entry point cannot reach, but a function reached only through a
//! branch that a constant decides (every other blend mode's integrator, behind
//! `switch (layer_blend())`) still reaches the driver, and lavapipe translates and optimises all of
//! it when it builds the pipeline, most of a first frame (bench/RESULTS.md, Session 20). So the
//! module is parsed and its constants set here (naga's `process_overrides`, as wgpu would), then
//! [`fold`] resolves what they decide: an `if` or `switch` whose condition is now a constant
//! keeps only its taken side, and a call of a function that now only returns a constant
//! (`layer_blend()` returning `PIPELINE_BLEND`) becomes that constant, so that the branches on it
//! fold too. naga's compaction then drops every function left unreachable. The folds only remove
//! code that cannot run, so the image is the same bits (the GPU suite runs on these modules).
//!
//! Written here because naga's constant evaluator works on expressions only: no pass of naga or
//! wgpu removes the statements of a branch that is never taken.

use std::borrow::Cow;
use std::collections::HashMap;

use naga::{BinaryOperator, Block, Expression, Function, Handle, Literal, Module, Statement, UnaryOperator};

/// The module of `source` for the entry point `entry_point` with `constants` applied and folded
/// ([`fold`]); `Err` with naga's message when the source does not parse or validate (the caller
/// then hands wgpu the source itself, which reports the same error).
pub(crate) fn specialized_module(source: &str, entry_point: &str, constants: &[(&str, f64)]) -> Result<Module, String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    let info = validator().validate(&module).map_err(|e| e.emit_to_string(source))?;
    let mut values = naga::back::PipelineConstants::default();
    for (name, value) in constants {
        values.insert((*name).to_owned(), *value);
    }
    let (specialised, _) = naga::back::pipeline_constants::process_overrides(
        &module,
        &info,
        Some((naga::ShaderStage::Compute, entry_point)),
        &values,
    )
    .map_err(|e| e.to_string())?;
    let mut specialised = match specialised {
        Cow::Borrowed(m) => m.clone(),
        Cow::Owned(m) => m,
    };
    fold(&mut specialised)?;
    naga::compact::compact(&mut specialised, naga::compact::KeepUnused::No);
    validator().validate(&specialised).map_err(|e| format!("the folded module does not validate: {:?}", e.as_inner()))?;
    Ok(specialised)
}

fn validator() -> naga::valid::Validator {
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
}

/// Folds every function of `module` (overrides already replaced by constants): branches on
/// constants keep their taken side, calls of functions that return a constant and do nothing
/// else become the constant, statements after a `return` go. `Err` where dropped code holds a
/// statement with a result other than a call's (an atomic, ...), which these folds leave alone.
pub(crate) fn fold(module: &mut Module) -> Result<(), String> {
    // naga orders functions so that a function only calls those before it: one pass in arena
    // order sees every callee folded before its callers.
    let mut returns: HashMap<Handle<Function>, Literal> = HashMap::new();
    let handles: Vec<Handle<Function>> = module.functions.iter().map(|(h, _)| h).collect();
    for h in handles {
        let mut function = std::mem::take(&mut module.functions[h]);
        fold_function(module, &mut function, &returns)?;
        if let Some(value) = constant_return(module, &function) {
            returns.insert(h, value);
        }
        module.functions[h] = function;
    }
    let mut entry_points = std::mem::take(&mut module.entry_points);
    let folded = entry_points.iter_mut().try_for_each(|ep| fold_function(module, &mut ep.function, &returns));
    module.entry_points = entry_points;
    folded
}

fn fold_function(module: &Module, function: &mut Function, returns: &HashMap<Handle<Function>, Literal>) -> Result<(), String> {
    // A call of a constant-returning function: its result becomes the literal, the call goes
    // (such a function has no effects: its body is a `return` of a constant).
    let mut replaced = Vec::new();
    collect_constant_calls(&function.body, returns, &mut replaced);
    for (result, value) in replaced {
        function.expressions[result] = Expression::Literal(value);
    }
    let values = literal_values(module, function);
    let body = std::mem::take(&mut function.body);
    let mut dropped = Dropped::default();
    function.body = fold_block(body, &values, returns, &mut dropped);
    if let Some(what) = dropped.unsupported {
        return Err(format!("dropped code holds {what}"));
    }
    // naga's validator wants every call's result expression made by its call: those of the
    // calls dropped become zero values of their type (nothing reads them: their uses went too).
    for (result, callee) in dropped.calls {
        let ty = module.functions[callee].result.as_ref().ok_or("a call with a result of a function without one")?.ty;
        function.expressions[result] = Expression::ZeroValue(ty);
    }
    Ok(())
}

/// What the folds of one function dropped that its expressions still name.
#[derive(Default)]
struct Dropped {
    /// Result expressions of dropped calls, with their callee.
    calls: Vec<(Handle<Expression>, Handle<Function>)>,
    /// A dropped statement of another kind with a result.
    unsupported: Option<&'static str>,
}

impl Dropped {
    fn block(&mut self, block: &Block) {
        block.iter().for_each(|s| self.statement(s));
    }

    fn statement(&mut self, statement: &Statement) {
        match statement {
            Statement::Call { function, result: Some(result), .. } => self.calls.push((*result, *function)),
            Statement::Atomic { .. } => self.unsupported = Some("an atomic"),
            Statement::WorkGroupUniformLoad { .. } => self.unsupported = Some("a workgroup uniform load"),
            Statement::RayQuery { .. } => self.unsupported = Some("a ray query"),
            Statement::SubgroupBallot { .. }
            | Statement::SubgroupGather { .. }
            | Statement::SubgroupCollectiveOperation { .. } => self.unsupported = Some("a subgroup operation"),
            _ => for_each_block(statement, |b| self.block(b)),
        }
    }
}

fn collect_constant_calls(
    block: &Block,
    returns: &HashMap<Handle<Function>, Literal>,
    out: &mut Vec<(Handle<Expression>, Literal)>,
) {
    for statement in block.iter() {
        match statement {
            Statement::Call { function, result: Some(result), .. } => {
                if let Some(value) = returns.get(function) {
                    out.push((*result, *value));
                }
            }
            _ => for_each_block(statement, |b| collect_constant_calls(b, returns, out)),
        }
    }
}

fn for_each_block(statement: &Statement, mut f: impl FnMut(&Block)) {
    match statement {
        Statement::Block(b) => f(b),
        Statement::If { accept, reject, .. } => {
            f(accept);
            f(reject);
        }
        Statement::Switch { cases, .. } => cases.iter().for_each(|c| f(&c.body)),
        Statement::Loop { body, continuing, .. } => {
            f(body);
            f(continuing);
        }
        _ => {}
    }
}

/// Each expression's value where it is a literal, a constant or an operation on those (in arena
/// order: operands come before their uses).
fn literal_values(module: &Module, function: &Function) -> HashMap<Handle<Expression>, Literal> {
    let mut values: HashMap<Handle<Expression>, Literal> = HashMap::new();
    for (h, e) in function.expressions.iter() {
        let value = match *e {
            Expression::Literal(l) => Some(l),
            Expression::Constant(c) => match module.global_expressions[module.constants[c].init] {
                Expression::Literal(l) => Some(l),
                _ => None,
            },
            Expression::Unary { op: UnaryOperator::LogicalNot, expr } => match values.get(&expr) {
                Some(Literal::Bool(b)) => Some(Literal::Bool(!b)),
                _ => None,
            },
            Expression::Binary { op, left, right } => match (values.get(&left), values.get(&right)) {
                (Some(&l), Some(&r)) => binary(op, l, r),
                _ => None,
            },
            _ => None,
        };
        if let Some(v) = value {
            values.insert(h, v);
        }
    }
    values
}

/// The comparisons and logic a pipeline's conditions are made of, on two literals of one type.
fn binary(op: BinaryOperator, l: Literal, r: Literal) -> Option<Literal> {
    use BinaryOperator as B;
    let ordering = match (l, r) {
        (Literal::U32(a), Literal::U32(b)) => a.partial_cmp(&b),
        (Literal::I32(a), Literal::I32(b)) => a.partial_cmp(&b),
        (Literal::F32(a), Literal::F32(b)) => a.partial_cmp(&b),
        (Literal::Bool(a), Literal::Bool(b)) => {
            return match op {
                B::LogicalAnd => Some(Literal::Bool(a && b)),
                B::LogicalOr => Some(Literal::Bool(a || b)),
                B::Equal => Some(Literal::Bool(a == b)),
                B::NotEqual => Some(Literal::Bool(a != b)),
                _ => None,
            }
        }
        _ => None,
    }?;
    use std::cmp::Ordering::{Equal, Greater, Less};
    let result = match op {
        B::Equal => ordering == Equal,
        B::NotEqual => ordering != Equal,
        B::Less => ordering == Less,
        B::LessEqual => ordering != Greater,
        B::Greater => ordering == Greater,
        B::GreaterEqual => ordering != Less,
        _ => return None,
    };
    Some(Literal::Bool(result))
}

fn fold_block(
    block: Block,
    values: &HashMap<Handle<Expression>, Literal>,
    returns: &HashMap<Handle<Function>, Literal>,
    dropped: &mut Dropped,
) -> Block {
    let mut out = Block::with_capacity(block.len());
    let mut statements = block.span_into_iter();
    while let Some((statement, span)) = statements.next() {
        let folded = match statement {
            Statement::If { condition, accept, reject } => match values.get(&condition) {
                Some(Literal::Bool(taken)) => {
                    let (kept, gone) = if *taken { (accept, reject) } else { (reject, accept) };
                    dropped.block(&gone);
                    Statement::Block(fold_block(kept, values, returns, dropped))
                }
                _ => Statement::If {
                    condition,
                    accept: fold_block(accept, values, returns, dropped),
                    reject: fold_block(reject, values, returns, dropped),
                },
            },
            Statement::Switch { selector, cases } => {
                let cases: Vec<naga::SwitchCase> = cases
                    .into_iter()
                    .map(|c| naga::SwitchCase { body: fold_block(c.body, values, returns, dropped), ..c })
                    .collect();
                let taken = values.get(&selector).and_then(|v| taken_cases(&cases, *v));
                let taken = taken.map(|range| {
                    for (i, case) in cases.iter().enumerate() {
                        if !range.contains(&i) {
                            dropped.block(&case.body);
                        }
                    }
                    let mut body = Block::new();
                    for case in &cases[range] {
                        body.extend_block(case.body.clone());
                    }
                    body
                });
                match taken {
                    // A `break` in it leaves the switch: flattened into a block, it would leave
                    // the enclosing loop instead, so the switch stays with that body only.
                    Some(body) if breaks_out(&body) => Statement::Switch {
                        selector,
                        cases: vec![naga::SwitchCase { value: naga::SwitchValue::Default, body, fall_through: false }],
                    },
                    Some(body) => Statement::Block(body),
                    None => Statement::Switch { selector, cases },
                }
            }
            Statement::Loop { body, continuing, break_if } => Statement::Loop {
                body: fold_block(body, values, returns, dropped),
                continuing: fold_block(continuing, values, returns, dropped),
                break_if,
            },
            Statement::Block(b) => Statement::Block(fold_block(b, values, returns, dropped)),
            // The call of a constant-returning function: its result is the literal now.
            Statement::Call { function, result: Some(_), .. } if returns.contains_key(&function) => continue,
            other => other,
        };
        let ends = terminates(&folded);
        out.push(folded, span);
        if ends {
            // What follows a `return` never runs.
            statements.by_ref().for_each(|(s, _)| dropped.statement(&s));
        }
    }
    out
}

/// The cases whose bodies the switch runs for `value`: its case, and those it falls through into.
fn taken_cases(cases: &[naga::SwitchCase], value: Literal) -> Option<std::ops::Range<usize>> {
    let matches = |v: &naga::SwitchValue| match (v, value) {
        (naga::SwitchValue::U32(a), Literal::U32(b)) => *a == b,
        (naga::SwitchValue::I32(a), Literal::I32(b)) => *a == b,
        _ => false,
    };
    let start = cases
        .iter()
        .position(|c| matches(&c.value))
        .or_else(|| cases.iter().position(|c| c.value == naga::SwitchValue::Default))?;
    let end = cases[start..].iter().position(|c| !c.fall_through).map_or(cases.len(), |i| start + i + 1);
    Some(start..end)
}

/// Whether `block` holds a `break` that is not inside a loop or switch of its own.
fn breaks_out(block: &Block) -> bool {
    block.iter().any(|s| match s {
        Statement::Break => true,
        Statement::Block(b) => breaks_out(b),
        Statement::If { accept, reject, .. } => breaks_out(accept) || breaks_out(reject),
        _ => false,
    })
}

/// Whether control never passes `statement` (a `return`, or a block that ends in one).
fn terminates(statement: &Statement) -> bool {
    match statement {
        Statement::Return { .. } | Statement::Kill => true,
        Statement::Block(b) => b.last().is_some_and(terminates),
        _ => false,
    }
}

/// The literal a function returns, if its folded body does nothing but return it.
fn constant_return(module: &Module, function: &Function) -> Option<Literal> {
    let values = literal_values(module, function);
    let mut block = &function.body;
    loop {
        let mut rest = block.iter().filter(|s| !matches!(s, Statement::Emit(_)));
        match (rest.next(), rest.next()) {
            (Some(Statement::Return { value: Some(v) }), None) => return values.get(v).copied(),
            (Some(Statement::Block(inner)), None) => block = inner,
            _ => return None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SOURCE: &str = r#"
override MODE: u32 = 0xffffffffu;
override FLAG: bool = false;
@group(0) @binding(0) var<storage, read_write> out: array<f32>;
@group(0) @binding(1) var<storage, read> modes: array<u32>;

fn mode() -> u32 {
    if (MODE != 0xffffffffu) {
        return MODE;
    }
    return modes[0];
}
fn first() -> f32 { return out[1]; }
fn second() -> f32 { return out[2] * 2.0; }
// A constant-returning function: its calls become the constant.
fn ten() -> f32 { return 10.0; }
fn third(x: f32) -> f32 { return x * 3.0; }

@compute @workgroup_size(1)
fn main() {
    var v = 0.0;
    switch (mode()) {
        case 0u: { v = first(); }
        case 1u, 2u: { v = second(); }
        default: { v = third(v); }
    }
    if (FLAG && mode() == 1u) {
        v += ten();
    }
    out[0] = v;
}
"#;

    fn functions(module: &Module) -> Vec<String> {
        module.functions.iter().filter_map(|(_, f)| f.name.clone()).collect()
    }

    #[test]
    fn constants_fold_their_branches_and_unreachable_functions_go() {
        let m = specialized_module(SOURCE, "main", &[("MODE", 1.0), ("FLAG", 1.0)]).expect("module");
        assert_eq!(functions(&m), ["second"], "only the taken case's callee is left");
        let m = specialized_module(SOURCE, "main", &[("MODE", 7.0)]).expect("module");
        assert_eq!(functions(&m), ["third"], "no case matches: the default's");
        // Left to the record: every case stays, and the function that reads it.
        let m = specialized_module(SOURCE, "main", &[]).expect("module");
        assert_eq!(functions(&m), ["mode", "first", "second", "third"]);
    }

    #[test]
    fn a_break_out_of_a_switch_keeps_the_switch() {
        let source = SOURCE.replace("case 0u: { v = first(); }", "case 0u: { v = first(); if (v > 0.5) { break; } v = 4.0; }");
        let m = specialized_module(&source, "main", &[("MODE", 0.0)]).expect("module");
        let ep = &m.entry_points[0].function;
        let cases = ep.body.iter().find_map(|s| match s {
            Statement::Switch { cases, .. } => Some(cases.len()),
            _ => None,
        });
        assert_eq!(cases, Some(1), "the switch stays, with the taken case only");
        assert_eq!(functions(&m), ["first"]);
    }

    /// Every ray caster module, specialised for each blend mode and interpolation (shading and
    /// gradient opacity on and off, packed and not), validates and writes SPIR-V.
    #[test]
    fn every_pipelines_module_folds_into_a_valid_module() {
        use crate::shaders::{self, TexelKind};
        let modules = [
            (shaders::compose_volume(TexelKind::Float, false), shaders::ENTRY_POINT),
            (shaders::compose_volume(TexelKind::Uint, true), shaders::ENTRY_POINT),
            (shaders::compose_filtered(false), shaders::ENTRY_POINT),
            (shaders::compose_filtered(true), shaders::ENTRY_POINT),
        ];
        for (source, entry) in &modules {
            for blend in 0..6 {
                for interpolation in 0..3 {
                    for (shade, go, packed) in [(0, 0, 0), (1, 1, 1), (0, 1, 0), (1, 0, 1)] {
                        let constants = [
                            ("PIPELINE_BLEND", f64::from(blend)),
                            ("PIPELINE_INTERPOLATION", f64::from(interpolation)),
                            ("PIPELINE_SHADE", f64::from(shade)),
                            ("PIPELINE_CLASSIFY_FIRST", 0.0),
                            ("PIPELINE_GRADIENT_OPACITY", f64::from(go)),
                            ("PACKED_CELLS", f64::from(packed)),
                        ];
                        let module = specialized_module(source, entry, &constants)
                            .unwrap_or_else(|e| panic!("blend {blend}, interpolation {interpolation}: {e}"));
                        let info = validator().validate(&module).expect("valid");
                        naga::back::spv::write_vec(&module, &info, &naga::back::spv::Options::default(), None)
                            .unwrap_or_else(|e| panic!("blend {blend}, interpolation {interpolation}: {e}"));
                    }
                }
            }
        }
        let others = [
            (shaders::compose_scene(), shaders::SCENE_ENTRY_POINT),
            (shaders::compose_lit_scene(), shaders::SCENE_ENTRY_POINT),
            (shaders::compose_path(), shaders::PATH_ENTRY_POINT),
        ];
        for (source, entry) in &others {
            let module = specialized_module(source, entry, &[]).unwrap_or_else(|e| panic!("{entry}: {e}"));
            let info = validator().validate(&module).expect("valid");
            naga::back::spv::write_vec(&module, &info, &naga::back::spv::Options::default(), None).expect("SPIR-V");
        }
    }

    #[test]
    fn a_source_that_does_not_parse_is_an_error() {
        let e = specialized_module("fn main( {", "main", &[]).unwrap_err();
        assert!(e.contains("error"), "{e}");
    }
}
