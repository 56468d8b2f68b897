//! The pest grammar of the `.shhs` language (`grammar/shhs.pest`) and its derived parser.
//!
//! This crate knows nothing of the AST: it turns text into a pest parse tree, and names
//! each rule in the words a model's author would use, for syntax errors.

use pest_derive::Parser;

/// The derived parser. Parse a whole file with `ShhsParser::parse(Rule::file, text)`.
#[derive(Parser)]
#[grammar = "shhs.pest"]
pub struct ShhsParser;

pub use pest::Parser;

impl Rule {
    /// What a person would call what this rule matches, for "expected …" messages.
    pub fn describe(self) -> &'static str {
        use Rule::*;
        match self {
            EOI => "the end of the file",
            file | item => "`use`, `component` or `model`",
            use_decl | kw_use => "`use \"file.shhs\"`",
            component | kw_component => "a `component`",
            model | kw_model => "a `model`",
            param_list => "a parameter list `(a, b = 2 Pa)`",
            param_spec => "a parameter",
            signal_mark => "`signal`",
            block => "a block `{ … }`",
            statement => "a statement",
            param_decl | kw_param => "`param`",
            port_decl | kw_port => "`port`",
            junction_decl | kw_junction => "`junction`",
            junction_kind => "a junction kind, `0` or `1`",
            element_decl | kw_element => "`element`",
            elem_args => "element arguments `(…)`",
            elem_arg | flag => "an element argument",
            law_block => "a law block `{ effort = … }`",
            named_arg => "an argument `name = value`",
            bond_decl | kw_bond => "`bond`",
            arrow => "a bond arrow `->` or `<-`",
            endpoint => "a bond end (an element, junction or `instance.port`)",
            input_decl | kw_input => "`input`",
            table_call | kw_table => "`table(\"file.csv\", …)`",
            map_decl | kw_map => "`map`",
            column_map => "a column mapping `name = column [unit]`",
            controller | kw_controller => "`controller`",
            ctrl_stmt => "`state`, `der(…)`, `signal` or `param`",
            state_decl | kw_state => "`state`",
            der_decl | kw_der => "`der(state) = …`",
            signal_decl | kw_signal => "`signal`",
            initial_decl | kw_initial => "`initial`",
            output_decl | kw_output => "`output`",
            energy_decl | kw_energy => "`energy`",
            kw_integral => "`integral(…)`",
            design_decl | kw_design => "`design NAME(min = …, max = …, step = …)`",
            require_decl | kw_require => "`require CONDITION, \"why\"`",
            follow_decl | kw_follow => "`follow FLOW = SPEED by SIGNAL holding STORAGES`",
            study_decl | kw_study => "`study(supplied = ENERGY, delivered = ENERGY, …)`",
            limit_decl | kw_limit => "`limit max(OUTPUT) <= VALUE`",
            kw_by => "`by SIGNAL`",
            kw_holding => "`holding STORAGE, …`",
            instance_decl => "a component instance `name = Component(…)`",
            expr | if_expr | or_expr | and_expr | not_expr | cmp_expr | add_expr | mul_expr
            | unary | pow_expr | atom => "an expression",
            not_op | kw_not => "`not`",
            cmp_op => "a comparison (`<`, `<=`, `==`, …)",
            add_op => "`+` or `-`",
            mul_op => "`*` or `/`",
            neg => "`-`",
            call => "a function call",
            quantity => "a number",
            number => "a number",
            unit | unit_factor | unit_name => "a unit (e.g. `Pa`, `N*m*s`, `cc/rev`)",
            unit_op => "`*` or `/` in a unit",
            unit_power => "a whole-number power",
            path => "a name",
            ident => "a name",
            string | string_inner => "a quoted string",
            keyword => "a keyword",
            kw_if => "`if`",
            kw_then => "`then`",
            kw_else => "`else`",
            kw_and => "`and`",
            kw_or => "`or`",
            WHITESPACE | COMMENT => "white space",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parses(rule: Rule, text: &str) -> bool {
        ShhsParser::parse(rule, text)
            .map(|p| p.as_str() == text)
            .unwrap_or(false)
    }

    #[test]
    fn units_bind_to_their_number_only() {
        assert!(parses(Rule::expr, "0.165 N*m*s"));
        assert!(parses(Rule::expr, "2 bar * x"));
        assert!(parses(Rule::expr, "if t > 1 s then 1 else 0"));
        assert!(parses(Rule::expr, "1 N*m/(rad/s)"));
        assert!(parses(Rule::expr, "3 s^-1"));
        assert!(!parses(Rule::quantity, "2 bar * x"));
    }

    #[test]
    fn keywords_are_not_names() {
        assert!(!parses(Rule::ident, "bond"));
        assert!(parses(Rule::ident, "bondage"));
        assert!(parses(Rule::ident, "débit"));
    }
}
